"""Reading recordings back with the Rerun SDK: metadata, series, and metrics recomputed from them.

Rerun 0.41 reads recordings through a catalog server; :class:`RecordingReader` starts one on the
loopback interface for the duration of a ``with`` block. The recomputed metrics use the same
formulas and the same settle-time rule (whole nanoseconds) as :mod:`hylos_sim.sim.metrics`, so for a
recording made at ``recording.truth_rate = run.sample_rate`` (the default) they equal the run's.
"""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..errors import HylosError
from ..files import pyplot, write_bytes
from ..signals import interrupt_since
from ..sim.config import BoundsConfig
from ..sim.metrics import METRICS, SOURCES, after_ns



def inspect_metrics() -> tuple[str, ...]:
    """The metrics a recording gives: those that reduce one recorded series (hylos_sim.sim.metrics.SOURCES)."""
    return tuple(n for n, m in METRICS.items() if m.source in SOURCES)


TRUTH_SERIES = ("/posture/pitch/true", "/posture/roll/true", "/tracking/cross_track", "/tracking/heading_error")
# the truth-rate series the recomputed metrics read that have a value at every sample


class RecordingError(HylosError):
    """A file that is not a readable, complete hylos-sim recording."""

    def __init__(self, path, message: str):
        super().__init__(f"{path}: {message}")


def rerun_command() -> str | None:
    """The ``rerun`` command beside this Python (its venv's), else on the PATH; None without one."""
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


def verify_file(path: Path) -> bool:
    """Refuse a missing or corrupt file (``rerun rrd verify``); returns whether it has its footer.

    A file without Rerun's footer (an index written at the end) is not refused here: recordings
    streamed to a viewer's server and saved by it have none. Whether the run in it is complete is
    decided by its end-of-run record (:class:`RecordingReader`).
    """
    if not path.is_file():
        raise RecordingError(path, "no such recording")
    cli = rerun_command()
    if cli is None:
        return True
    r = subprocess.run([cli, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    if r.returncode == 0:
        return True
    lines = [ln for ln in (r.stderr + r.stdout).splitlines() if ln.strip() and "INFO" not in ln]
    problems = [ln.split(": ", 1)[-1].strip() for ln in lines if str(path) in ln]
    if problems and all("Missing RRD footer" in p for p in problems):
        return False
    why = problems[0] if problems else (lines[-1] if lines else "verification failed")
    raise RecordingError(path, f"not a valid recording (corrupt): {why}")


class RecordingReader:
    """``with RecordingReader(path) as rec:`` gives ``rec.scenario``, ``rec.versions``, ``rec.series(...)``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __enter__(self) -> "RecordingReader":
        import rerun as rr

        from ..signals import RECEIVED

        self._signals = len(RECEIVED)
        self.has_footer = verify_file(self.path)
        self._server = rr.server.Server(host="127.0.0.1", datasets={"run": [str(self.path.resolve())]})
        self._server.__enter__()
        try:
            self._dataset = self._server.client().get_dataset("run")
            if not self._dataset.segment_ids():
                raise RecordingError(self.path, f"holds no recording: cut short or corrupt ({self._size()}"
                                     + ("" if self.has_footer else ", no Rerun footer") + ")")
            self.scenario_text = self._static_text("/meta/scenario")
            if self.scenario_text is None:
                if not self.has_footer:  # Rerun's batcher may write the small metadata chunks late: a cut file loses them
                    raise RecordingError(self.path, f"is cut short: {self._size()}, no Rerun footer, and its "
                                         "metadata (/meta/scenario) is not in what is there")
                raise RecordingError(self.path, "is not a hylos-sim recording (no /meta/scenario)")
            self.scenario = self._toml("/meta/scenario", self.scenario_text)
            self.versions = self._toml("/meta/versions", self._static_text("/meta/versions") or "")
            end = self._static_text("/meta/run_end")
            if end is None:
                raise RecordingError(self.path, "is truncated (cut short): it has no end-of-run record (/meta/run_end)"
                                     + ("" if self.has_footer else " and no Rerun footer") + f"; {self._reached()}")
            self.run_end = self._toml("/meta/run_end", end)
            if not isinstance(self.run_end.get("status", ""), str) or not isinstance(
                    self.run_end.get("sim_time", 0.0), (int, float)) or isinstance(self.run_end.get("sim_time"), bool):
                raise RecordingError(self.path, "its /meta/run_end is malformed (status must be text, sim_time a number)")
            if not all(isinstance(v, str) for v in self.versions.values()):
                raise RecordingError(self.path, "its /meta/versions is malformed (versions must be text)")
        except BaseException:
            self._server.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        self._server.__exit__(*exc)

    def text(self, entity: str) -> str | None:
        """A static text the recording holds (``/meta/external_controller``, say), or None."""
        return self._static_text(entity)

    def _reached(self) -> str:
        """How much of the run a cut recording holds: the time its traces reach, and its size."""
        try:
            t = self.series(TRUTH_SERIES[0])[0]
        except RecordingError:
            return f"it holds no samples ({self._size()})"
        duration = self.scenario.get("run", {}).get("duration") if isinstance(self.scenario.get("run"), dict) else None
        of = f" of the {duration:g} s run" if isinstance(duration, (int, float)) and not isinstance(duration, bool) else ""
        return f"its traces reach t = {t[-1] / 1e9:.2f} s{of} ({len(t)} samples, {self._size()})"

    def _size(self) -> str:
        try:
            return f"{self.path.stat().st_size / 2**10:.0f} KiB"
        except OSError:
            return "its size unknown"

    def cut_short(self, entities=TRUTH_SERIES) -> str | None:
        """Why the recording is cut short, with how much of it is there; None when it holds all that
        its end-of-run record says it should (``truth_samples`` in each truth series; recordings
        made before that key have only their end-of-run record checked)."""
        known = self.__dict__.setdefault("_cut", {})
        if entities not in known:
            known[entities] = self._cut_short(entities)
        return known[entities]

    def _cut_short(self, entities) -> str | None:
        footer = "" if self.has_footer else ", no Rerun footer"
        expected = self.run_end.get("truth_samples")
        if isinstance(expected, int) and not isinstance(expected, bool) and expected > 0:
            for entity in entities:
                try:
                    n = len(self.series(entity)[0])
                except RecordingError:
                    n = 0
                if n < expected:
                    return (f"is cut short: {entity} holds {n} of its {expected} samples "
                            f"({100 * n / expected:.0f} %; {self._size()}{footer})")
        return None

    def _toml(self, entity: str, text: str) -> dict:
        from ..config import parse_toml
        from ..errors import ConfigError

        try:
            return parse_toml(text, str(self.path), entity)
        except ConfigError as exc:  # not TOML, or nested too deep for Python's recursion
            raise RecordingError(self.path, f"its {entity} is {exc.message}") from None

    def _static_text(self, entity: str) -> str | None:
        try:
            table = self._dataset.filter_contents([entity]).reader(index=None).to_arrow_table()
        except Exception as exc:  # an entity that is not there gives an empty table: this is a failed read
            interrupt = interrupt_since(self._signals)  # a Ctrl-C inside the query (Rerun turns it into a
            if interrupt is not None:  # RuntimeError): the interrupt, not "not a hylos-sim recording"
                raise interrupt from None
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise RecordingError(self.path, f"its {entity} could not be read ({type(exc).__name__}: {first})") from None
        col = f"{entity}:TextDocument:text"
        if col not in table.column_names or table.num_rows == 0:
            return None
        value = table.column(col).to_pylist()[0]
        return value[0] if isinstance(value, list) else value

    def series(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """(time_ns, values) of a scalar series; values (n,) or (n, k) for multi-series entities."""
        try:
            table = self._dataset.filter_contents([entity]).reader(index="sim_time").to_arrow_table()
        except Exception as exc:  # no such entity or timeline: the recording is not one of ours, or cut
            raise RecordingError(self.path, f"has no series {entity} ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
        col = f"{entity}:Scalars:scalars"
        if col not in table.column_names or "sim_time" not in table.column_names:
            raise RecordingError(self.path, f"has no series {entity}")
        try:
            t = table.column("sim_time").cast("int64").to_numpy(zero_copy_only=False)
            values = table.column(col).to_pylist()
            keep = [i for i, v in enumerate(values) if v is not None]
            t = t[keep]
            vals = np.array([values[i] for i in keep], dtype=float)
        except (ValueError, TypeError) as exc:
            raise RecordingError(self.path, f"its series {entity} is malformed ({exc})") from None

        order = np.argsort(t, kind="stable")
        vals = vals[order]
        return t[order], vals[:, 0] if vals.ndim == 2 and vals.shape[1] == 1 else vals


def recorded_metrics(rec: RecordingReader) -> dict[str, float]:
    """The metrics that reduce one recorded series (:func:`inspect_metrics`: max, RMS and p99 of
    the pitch and roll errors, path and heading error, slip), each with its own formula
    (:attr:`hylos_sim.sim.metrics.Metric.reduce`) on the recorded series of its source.

    A run that stopped or was interrupted before its first sample has no series: its metrics are
    NaN (absent). A complete run without them is refused (RecordingError).
    """
    try:
        settle = float(rec.scenario.get("bounds", {}).get("settle_time", BoundsConfig().settle_time))
    except (TypeError, ValueError, AttributeError):
        raise RecordingError(rec.path, "its /meta/scenario has a malformed bounds.settle_time") from None
    ended_early = rec.run_end.get("status", "complete") != "complete" or rec.cut_short() is not None

    def series(entity):
        try:
            return rec.series(entity)
        except RecordingError:
            if ended_early:
                return np.zeros(0, dtype=np.int64), np.zeros(0)
            raise

    names = inspect_metrics()
    after = {}  # each source's values after the settle time (as runs decide it: whole nanoseconds)
    for name in {METRICS[k].source for k in names}:
        t, v = series(SOURCES[name])
        keep = after_ns(t, settle)
        after[name] = np.abs(v[keep]) if v.ndim == 1 else v[keep]
    return {k: METRICS[k].reduce(after[METRICS[k].source]) for k in names}


def summary(rec: RecordingReader) -> dict:
    sc = rec.scenario
    if not isinstance(sc.get("run", {}), dict) or not isinstance(sc.get("name", ""), str):
        raise RecordingError(rec.path, "its /meta/scenario is malformed (run must be a table, name text)")
    try:
        float(sc.get("run", {}).get("duration", 0.0))
    except (TypeError, ValueError):
        raise RecordingError(rec.path, "its /meta/scenario has a malformed run.duration") from None
    cut = rec.cut_short()
    return {"file": str(rec.path), "scenario": sc.get("name", "?"), "description": sc.get("description", ""),
            "duration_s": float(sc.get("run", {}).get("duration", float("nan"))),
            "sim_time_s": float(rec.run_end.get("sim_time", float("nan"))),
            "status": rec.run_end.get("status", "?") if cut is None else f"cut short, {cut.removeprefix('is cut short: ')}",
            "cut_short": cut, "footer": rec.has_footer, "versions": rec.versions, "metrics": recorded_metrics(rec)}


def plot(rec: RecordingReader, out: Path) -> None:
    """Pitch and roll against the ground slope, with the bounds, to a PNG, PDF or SVG by ``out``'s
    suffix (``-``: a PNG on standard output); needs matplotlib."""
    plt = pyplot()
    bounds = rec.scenario.get("bounds", {})
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, angle in zip(axes, ("pitch", "roll")):
        for name, style in (("ground", "k-"), ("true", "C0-"), ("measured", "C7:")):
            t, v = rec.series(f"/posture/{angle}/{name}")
            ax.plot(t / 1e9, v, style, lw=1.4 if name != "measured" else 0.8, label=name)
        b = bounds.get("max", {}).get(f"{angle}_error_max_deg")
        if b is not None:
            ax.axhspan(-b, b, color="C0", alpha=0.08, lw=0, label=f"bound +-{b:g}")
        ax.axvline(float(bounds.get("settle_time", 0.0)), color="0.6", lw=0.8)
        ax.set_ylabel(f"{angle} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=4)
    axes[1].set_xlabel("sim_time (s)")
    fig.suptitle(f"{rec.scenario.get('name', '')}: {rec.path.name}")
    fig.tight_layout()
    image = io.BytesIO()
    fig.savefig(image, format=Path(out).suffix.lstrip(".").lower() if str(out) != "-" else "png", dpi=110)
    plt.close(fig)
    write_bytes(out, image.getvalue(), "--plot")

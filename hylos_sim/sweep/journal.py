"""A sweep's journal, ``runs.jsonl`` in its output folder: a row a finished run (a
:class:`hylos_sim.campaign.RunRecord`'s JSON), appended as it comes back, so that an interrupted sweep resumes without redoing it. What a row's results depend
on besides its overrides (:func:`sweep_identity`), how a line is read back (:func:`parse_row`),
the whole journal read in one pass (:func:`read_rows`) and a torn last line cut (:func:`repair`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..errors import HylosError
from ..files import read_regular
from ..campaign.record import LOST, RunRecord, run_id  # noqa: F401 (LOST: how a lost run's error starts)
from .spec import Sweep

RUNS_LOG_LIMIT = 1 << 30  # bytes of runs.jsonl read back (a row is about 2 KB: 100k runs take 0.2 GiB)


FILE_KEYS = ("controller.class", "controller.search_path", "terrain.name", "terrain.file")  # keys that name input files


def sweep_identity(sweep: Sweep) -> str:
    """What a sweep's results depend on besides each run's overrides (its ``run_id``): the bytes of
    the base scenario, of the files it reads (terrain definition, heightmap, controller module),
    of the files each distinct varied choice of those reads (a sweep varying ``controller.class``
    or ``terrain.name``: every module and definition it names) and the versions. A finished row
    made under another identity is stale and run again."""
    import hashlib

    from ..scenario import input_files, load_scenario
    from ..version import versions

    h = hashlib.sha1(json.dumps(versions(), sort_keys=True).encode())
    files: dict[str, Path | None] = {str(sweep.scenario): Path(sweep.scenario)}
    choices = {json.dumps({k: p[k] for k in FILE_KEYS if k in p}, sort_keys=True, default=str): p
               for p in sweep.points()} if any(k in sweep.vary for k in FILE_KEYS) else {"": sweep.fixed}
    for point in choices.values():  # one scenario a distinct choice of files, not one a point
        for _, path in input_files(load_scenario(sweep.scenario, point)):
            files.setdefault(str(path), path)
    for name, path in sorted(files.items()):
        h.update(name.encode() + b"\0")
        if path is not None and path.is_file():
            h.update(hashlib.sha1(path.read_bytes()).digest())
    return h.hexdigest()[:12]


def parse_row(line: bytes) -> tuple[RunRecord | None, str]:
    """A runs.jsonl line as a record (:meth:`RunRecord.from_json`), or (None, why not)."""
    try:
        row = json.loads(line.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "not UTF-8"
    except json.JSONDecodeError:
        return None, "not JSON (torn or corrupt)"
    try:
        return RunRecord.from_json(row), ""
    except ValueError as exc:
        return None, str(exc)


def read_rows(path: Path) -> tuple[dict[str, RunRecord], list[tuple[int, str]]]:
    """The journal's rows by run id (the last row of a run is the one that counts), and the lines
    that are not a run's row as ``(line number, why)``; none when there is no journal yet."""
    out: dict[str, RunRecord] = {}
    skipped: list[tuple[int, str]] = []
    try:
        raw = read_regular(path, RUNS_LOG_LIMIT)
    except FileNotFoundError:
        return out, skipped
    except OSError as exc:
        raise HylosError(f"{path}: cannot be read ({exc.strerror})") from None
    except ValueError as exc:  # a FIFO (it hung), a link to /dev/full (it grew the process to 24 GB), too large
        raise HylosError(f"{path}: {exc}: the sweep's log must be a regular file of at most "
                         f"{RUNS_LOG_LIMIT >> 30} GiB") from None
    for n, line in enumerate(raw.split(b"\n"), 1):
        if not line.strip():
            continue
        row, why = parse_row(line)
        if row is None:
            skipped.append((n, why))
        else:
            out[row.run_id] = row
    return out, skipped


def repair(path: Path) -> None:
    """Cut a torn last line (an interrupted write) so that the next row starts on a line of its own."""
    try:
        with path.open("rb+") as fh:
            size = fh.seek(0, os.SEEK_END)
            if size == 0:
                return
            fh.seek(size - 1)
            if fh.read(1) == b"\n":
                return
            fh.seek(max(0, size - (1 << 20)))
            tail = fh.read()
            cut = tail.rfind(b"\n")
            last = tail[cut + 1:]
            if parse_row(last)[0] is not None:  # whole but for its newline: keep it
                fh.write(b"\n")
            elif cut >= 0 or size <= (1 << 20):
                fh.truncate(size - len(last))
    except FileNotFoundError:
        pass


def append(log, row: RunRecord, default=None) -> None:
    """One record onto the open journal, flushed: a sweep killed after this keeps it."""
    log.write(json.dumps(row.to_json(), default=default) + "\n")
    log.flush()

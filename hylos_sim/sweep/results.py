"""A sweep's results: one table a run (``results.parquet``, ``results.csv`` on request, written
atomically with the versions in the schema) and the summary printed at the end, both from the
runs' records (:class:`hylos_sim.campaign.RunRecord`; a row read as JSON is taken too)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..campaign.record import RunRecord
from ..files import atomic_path

INT64 = (-(2**63), 2**63 - 1)


def jsonable(v):
    """A value json cannot write, as it can (``json.dumps(..., default=jsonable)``): numpy's
    integers and floats as Python's, anything else as its ``str``."""
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return str(v)


def records(rows: list) -> list[RunRecord]:
    """The rows as records: a dict (a row as runs.jsonl holds it) read with :meth:`RunRecord.from_json`."""
    return [r if isinstance(r, RunRecord) else RunRecord.from_json(r, check_id=False) for r in rows]


def results_table(rows: list[RunRecord]):
    """One row per run: its overrides (a column per key), every metric, pass, failures, error.

    The columns are Python lists of JSON scalars. PyArrow's conversion of Python objects
    (``pa.table`` on lists) imports pandas, 0.3-0.4 s of CPU in a sweep's process, only to ask
    whether the lists are pandas objects; so where every column has one type that the
    conversion would infer too (:func:`_arrow_type`), the table is parsed from JSON lines with
    that schema instead (PyArrow's JSON reader, no pandas): the same table, value for value
    (``tests/test_sweep.py``). Any other column (mixed types, a float that JSON cannot hold)
    goes through ``pa.table`` as before.
    """
    import pyarrow as pa

    rows = records(rows)
    keys = sorted({k for r in rows for k in r.overrides})
    metrics = sorted({k for r in rows for k in r.metrics})
    cols: dict[str, list] = {"run_id": [r.run_id for r in rows]}
    for k in keys:
        vals = [r.overrides.get(k) for r in rows]
        cols[k] = [json.dumps(v) if isinstance(v, (list, dict)) else v for v in vals]
    for k in metrics:
        cols[k] = [r.metrics.get(k) for r in rows]
    cols["passed"] = [bool(r.passed) for r in rows]
    cols["failures"] = ["; ".join(r.failures) for r in rows]
    cols["error"] = [r.error or "" for r in rows]
    cols["wall_s"] = [float(r.wall_s) for r in rows]
    cols["overrides"] = [json.dumps(r.overrides, sort_keys=True, default=jsonable) for r in rows]
    types = [_arrow_type(pa, v) for v in cols.values()]
    if not rows or any(t is None for t in types):
        return pa.table(cols)
    import io

    import pyarrow.json as pj

    schema = pa.schema(list(zip(cols, types)))
    names = list(cols)
    lines = "".join(json.dumps(dict(zip(names, vals))) + "\n" for vals in zip(*cols.values())).encode()
    table = pj.read_json(io.BytesIO(lines), read_options=pj.ReadOptions(use_threads=False, block_size=len(lines) + 1),
                         parse_options=pj.ParseOptions(explicit_schema=schema, unexpected_field_behavior="error"))
    return table.select(names)


def _arrow_type(pa, values: list):
    """The Arrow type ``pa.array(values)`` infers for a column of JSON scalars, where it is one of
    null, bool, int64, float64 and string; None for anything else (mixed kinds, an int beyond
    int64, a float that is not finite: JSON holds no NaN or infinity)."""
    kinds = {type(v) for v in values} - {type(None)}
    if not kinds:
        return pa.null()
    if kinds == {bool}:
        return pa.bool_()
    if kinds == {str}:
        return pa.string()
    if kinds == {int}:
        return pa.int64() if all(v is None or INT64[0] <= v <= INT64[1] for v in values) else None
    if kinds <= {int, float}:
        return pa.float64() if all(v is None or math.isfinite(v) for v in values) else None
    return None


def preload_writer() -> "threading.Thread":  # noqa: F821
    """Import what :func:`write_results` needs (PyArrow with its JSON reader and Parquet writer:
    about 0.15 s) and read the versions it stamps (:func:`.version.versions`, whose package
    metadata takes 40 ms more) on a background thread while the runs go on, so that the results
    are written as soon as the last run ends. Start it after the worker processes are forked
    (join it before forking more). The thread is a daemon: a sweep that stops early does not
    wait for it."""
    import threading

    def load() -> None:
        try:
            from ..version import versions

            versions()
            import pyarrow  # noqa: F401
            import pyarrow.json  # noqa: F401
            import pyarrow.parquet  # noqa: F401
        except Exception:  # write_results will say what is missing
            pass

    t = threading.Thread(target=load, name="hylos-sim results writer", daemon=True)
    t.start()
    return t


def write_results(rows: list[RunRecord], out_dir: Path, csv: bool = False) -> list[Path]:
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from ..version import versions

    table = results_table(rows)
    # the versions that made the numbers: schema metadata, read back with pq.read_schema(path).metadata
    meta = {**(table.schema.metadata or {}), b"hylos_sim.versions": json.dumps(versions(), sort_keys=True).encode()}
    table = table.replace_schema_metadata(meta)
    written = [out_dir / "results.parquet"]
    with atomic_path(written[0]) as tmp:
        pq.write_table(table, tmp)
    if csv:
        written.append(out_dir / "results.csv")
        with atomic_path(written[1]) as tmp:
            pacsv.write_csv(table, tmp)
    return written


def summarise(rows: list[RunRecord], worst: int = 5) -> str:
    rows = records(rows)
    n = len(rows)
    passed = sum(r.passed for r in rows)
    errors = [r for r in rows if r.error]
    lines = [f"{passed} of {n} runs kept their bounds ({100 * passed / max(n, 1):.0f} %); {len(errors)} stopped with an error"]
    for name in ("pitch_error_max_deg", "roll_error_max_deg"):
        v = np.array([r.metrics.get(name) for r in rows if r.metrics.get(name) is not None], dtype=float)
        if v.size:
            q = np.percentile(v, [0, 50, 90, 100])
            lines.append(f"  {name}: min {q[0]:.2f}, median {q[1]:.2f}, p90 {q[2]:.2f}, max {q[3]:.2f}")

    def badness(r):
        m = r.metrics
        return (r.error is not None, max(m.get("pitch_error_max_deg") or 0.0, m.get("roll_error_max_deg") or 0.0))

    lines.append(f"  worst {min(worst, n)}:")
    for r in sorted(rows, key=badness, reverse=True)[:worst]:
        m = r.metrics
        what = r.error or (f"pitch {m.get('pitch_error_max_deg') or float('nan'):.2f}, roll {m.get('roll_error_max_deg') or float('nan'):.2f} deg"
                           + (f"; {r.failures[0]}" if r.failures else ""))
        lines.append(f"    {r.run_id} {json.dumps(r.overrides, sort_keys=True)}: {what}")
    return "\n".join(lines)

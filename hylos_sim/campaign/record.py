"""One run as a record (:class:`RunRecord`): its id, overrides, error, metrics and broken bounds,
the one shape the journal (``runs.jsonl``), check's rows and reports and the results tables share.
The records are made in the workers by the runner handed in from above (the run path's
:func:`hylos_sim.run.run_batch`) and travel back pickled.

:meth:`RunRecord.to_json` writes today's row (the keys of the dict rows of before, none renamed) and
:meth:`RunRecord.from_json` reads any row written since the sweeps began: keys it does not know
are kept (``extra``) and written back. A record also reads as a mapping (``record["metrics"]``,
``record.get("lost")``) for code written against the dict rows.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import traceback
from dataclasses import dataclass, field
from typing import Any

from ..errors import HylosError

LOST = "the run was lost"  # how a lost run's error starts: it is done again on resume


def run_id(overrides: dict) -> str:
    return hashlib.sha1(json.dumps(overrides, sort_keys=True, default=str).encode()).hexdigest()[:12]


# the keys a row must hold, with their types (a row without one is not a run's)
REQUIRED = {"run_id": str, "overrides": dict, "metrics": dict, "failures": list, "passed": bool}
OPTIONAL = ("lost", "traceback", "output_error", "batch", "identity")  # written only when set


@dataclass
class RunRecord:
    """A run's outcome: ``error`` None when it completed; ``failures`` its broken bounds as text;
    ``metrics`` JSON numbers (NaN as None); ``wall_s`` the batch's wall time; ``lost`` True when it
    did not come back from its worker (done again on resume); ``identity`` what else its results
    depend on (:func:`hylos_sim.sweep.journal.sweep_identity`)."""

    run_id: str
    overrides: dict
    error: str | None = None
    failures: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    passed: bool = False
    wall_s: float = 0.0
    lost: bool = False
    traceback: str | None = None
    output_error: str | None = None
    batch: int | None = None
    identity: str | None = None
    extra: dict = field(default_factory=dict)  # keys of a row this version does not know, kept

    @classmethod
    def new(cls, overrides: dict) -> "RunRecord":
        """A run's record before it has run: its id and overrides, no error, no metrics yet."""
        return cls(run_id(overrides), overrides)

    @classmethod
    def failed(cls, overrides: dict, error: str) -> "RunRecord":
        """The record of a run that did not come back from its worker (lost: done again on resume)."""
        return cls(run_id(overrides), overrides, error=error, lost=True)

    def fill(self, out) -> None:
        """A finished run's error, metrics (NaN as None) and broken bounds, from its :class:`RunOutcome`."""
        self.error = out.error
        self.metrics = out.metrics_json()
        self.failures = [str(f) for f in out.failures]

    def raised(self, exc: BaseException) -> None:
        """A run that raised: the error in one line, the traceback too where it is a bug, not bad input."""
        self.error = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, HylosError):
            self.traceback = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=5))

    def is_lost(self) -> bool:
        return self.lost or str(self.error or "").startswith(LOST)

    def to_json(self) -> dict[str, Any]:
        """The row as runs.jsonl holds it: the required keys, ``error`` and ``wall_s``, the optional
        ones where set, and any key read from an older or newer row."""
        out: dict[str, Any] = {"run_id": self.run_id, "overrides": self.overrides, "error": self.error,
                               "failures": self.failures, "metrics": self.metrics, "passed": self.passed,
                               "wall_s": self.wall_s}
        for key in OPTIONAL:
            value = getattr(self, key)
            if value not in (None, False):
                out[key] = value
        return {**self.extra, **out}

    @classmethod
    def from_json(cls, row: Any, check_id: bool = True) -> "RunRecord":
        """A row read back (any row written since the sweeps began); ValueError saying why it is
        not a run's: not an object, a key missing or of the wrong type, a run id that does not
        match its overrides (``check_id``: a row of the journal; a row made by hand for a table
        need not be one)."""
        if not isinstance(row, dict):
            raise ValueError("not a JSON object")
        for key, tp in REQUIRED.items():
            if not isinstance(row.get(key), tp):
                raise ValueError(f"no {key!r}" if key not in row else f"{key!r} is not a {tp.__name__}")
        if not (row.get("error") is None or isinstance(row["error"], str)):
            raise ValueError("'error' is not a string")
        wall = row.get("wall_s", 0.0)
        if not isinstance(wall, (int, float)) or isinstance(wall, bool):
            raise ValueError("'wall_s' is not a number")
        if check_id:
            try:
                rid = run_id(row["overrides"])
            except (TypeError, ValueError):
                raise ValueError("its overrides do not serialise") from None
            if rid != row["run_id"]:
                raise ValueError("its run_id does not match its overrides")
        known = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        kw = {k: row[k] for k in known if k in row}
        kw["lost"] = bool(kw.get("lost", False))
        kw["wall_s"] = wall
        return cls(**kw, extra={k: v for k, v in row.items() if k not in known})

    # read as a mapping, as the dict rows were
    def __getitem__(self, key: str) -> Any:
        if key in self.extra:
            return self.extra[key]
        if key == "extra" or key not in {f.name for f in dataclasses.fields(self)}:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default: Any = None) -> Any:
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key: str) -> bool:
        return key in self.to_json()

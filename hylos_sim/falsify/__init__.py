"""Falsification: search a scenario's keys for where the controller breaks its requirements,
judged over seeds (docs/falsify.md). The search (:mod:`.search`) runs on the campaign engine; the
runs are the runner's, handed in from above (the run path's :func:`hylos_sim.run.run_batch`)."""

from .api import FalsifyOptions, FalsifyResult, run_falsify  # noqa: F401

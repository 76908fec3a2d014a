"""The campaign engine under every campaign (sweep, check, the falsifier to come): a list of runs
(:class:`Run`: a scenario file, its overrides, the seed among them) in lock-step batches, longest
first and the last ones split (:mod:`.batches`), on a local process pool or a Dask scheduler
(:mod:`.executors`), a typed record each (:class:`RunRecord`, :mod:`.record`), a point lost with
a dead worker run again alone, once (:mod:`.engine`). The runs themselves are the runner's, handed
in from above (the run path's :func:`hylos_sim.run.run_batch`)."""

from .batches import Run, plan, schedule  # noqa: F401
from .engine import execute  # noqa: F401
from .executors import ExecutorLost, local_pool, remote_executor  # noqa: F401
from .record import LOST, RunRecord, run_id  # noqa: F401

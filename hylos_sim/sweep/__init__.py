"""Parameter sweeps: a base scenario, the keys to vary, every run's metrics in one table.

:mod:`.spec` loads sweep files and gives their points, :mod:`.engine` runs the points not yet
done on the campaign engine (:mod:`hylos_sim.campaign`: lock-step batches on local processes or
Dask), :mod:`.journal` keeps ``runs.jsonl`` (a finished run a record:
:class:`hylos_sim.campaign.RunRecord`), :mod:`.results` writes the table and :mod:`.api` runs a
whole sweep (:func:`run_sweep`: lock, resume, executor, Ctrl-C, results, plot). The runs
themselves are the run path's (:func:`hylos_sim.run.run_batch`), handed in from above.
"""

from ..campaign import local_pool, remote_executor, run_id  # noqa: F401
from .api import SweepOptions, SweepResult, run_sweep  # noqa: F401
from .engine import SweepRun  # noqa: F401
from .plots import plot_summary  # noqa: F401
from .results import results_table, summarise, write_results  # noqa: F401
from .spec import load_sweep  # noqa: F401

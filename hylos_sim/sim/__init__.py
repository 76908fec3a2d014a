"""The simulation: the closed loop, its run logs, the metrics, and the one function that runs a scenario."""

from . import metric_terms  # noqa: F401 (registers the metrics, in their order, in metrics.METRICS)

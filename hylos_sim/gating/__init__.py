"""Gating in one room: scenarios over seeds (:mod:`.check`), the gates over seeds (:mod:`.gates`),
paired comparisons against a baseline (:mod:`.baseline`), the reports (:mod:`.reports`: table,
JUnit, markdown, JSON), the controller checker (:mod:`.controller_check`) and a whole check for a
Python caller (:mod:`.api`: :func:`run_check`). The runs are the campaign engine's
(:mod:`hylos_sim.campaign`), with the runner handed in from above."""

from .api import CheckOptions, CheckResult, run_check  # noqa: F401

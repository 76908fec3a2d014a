"""Scenario gates in pytest, for teams whose CI is pytest (docs/ci.md).

A test module of your own::

    import pytest
    from hylos_sim import testing

    @pytest.mark.parametrize("scenario", testing.scenarios())          # every shipped scenario (tags=["ci"]: the quick ones)
    def test_gates(scenario):
        testing.assert_gates(scenario, overrides={"controller.class": "my_pkg.ctl:MyController"})

``pytest --junitxml=out.xml`` then reports a testcase per scenario. :func:`assert_gates` runs the
scenario over its seeds (its ``bounds.seeds.count``, or ``seeds``) on the same lock-step batches as
``hylos-sim check``, and fails with every broken gate in the message, each with the command that runs
its worst seed again. The same judgement as ``hylos-sim check`` (:mod:`hylos_sim.gating.check`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .gating.check import ScenarioCheck, prepare, run_all


def scenarios(items: list[str] | None = None, tags: list[str] | None = None) -> list:
    """``pytest.param`` per scenario (names, files or folders; default: every shipped one), with the
    scenario's name as the test id; ``tags``: only those carrying any of them (``tags=["ci"]``, as
    ``hylos-sim check --tag ci``)."""
    import pytest

    from .gating.check import resolve

    return [pytest.param(label, id=path.stem) for label, path in resolve(list(items or []), tags)]


def run_gates(scenario: str | Path, seeds: int | None = None, overrides: dict[str, Any] | None = None,
              workers: int | None = None) -> ScenarioCheck:
    """Run one scenario over its seeds and judge its gates; the :class:`~hylos_sim.gating.check.ScenarioCheck`."""
    from .run import run_batch

    (check,) = prepare([str(scenario)], seeds, dict(overrides or {}))
    run_all([check], run_batch, workers=workers)
    return check


def assert_gates(scenario: str | Path, seeds: int | None = None, overrides: dict[str, Any] | None = None,
                 workers: int | None = None) -> ScenarioCheck:
    """:func:`run_gates`, then ``AssertionError`` naming every broken gate and stopped run."""
    check = run_gates(scenario, seeds, overrides, workers)
    problems = [f"{g.name}: {g.message()}; reproduce: {check.reproduce(g.worst_seed)}" for g in check.gates if not g.passed]
    problems += [f"seed {k} stopped: {why}; reproduce: {check.reproduce(k)}" for k, why in check.stopped()]
    if problems:
        raise AssertionError(f"{check.name} over {len(check.seeds)} seed(s): " + "\n  ".join([""] + problems))
    return check

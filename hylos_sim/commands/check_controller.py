"""``hylos-sim check-controller``: a controller class against the port (docs/extending.md)."""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from .common import parse_overrides


@dataclass(frozen=True)
class CheckControllerOptions:
    """What ``hylos-sim check-controller`` checks; a Python caller builds one and calls
    :func:`check_controller_command`."""

    controller: str  # the class, 'package.module:Class' (Python path, beside the scenario or the working folder)
    scenario: str | Path = "flat_line"  # the scenario file or shipped name giving the context and the recorded run
    overrides: Mapping[str, Any] = field(default_factory=dict)  # scenario key -> value (--set KEY=VALUE, parsed)


@dataclass(frozen=True)
class ControllerReport:
    """What the check found: the printed text and the exit code (0 all passed, 1 a check failed)."""

    text: str  # the heading, a PASS/FAIL line a check, the tally
    exit_code: int  # 0 all passed, 1 a check failed
    checks: tuple  # the gating.controller_check.Check of each check, in order


def check_controller_options(args: argparse.Namespace) -> CheckControllerOptions:
    """The options of parsed ``hylos-sim check-controller`` arguments."""
    return CheckControllerOptions(controller=args.controller, scenario=args.scenario, overrides=parse_overrides(args.set))


def check_controller_command(opts: CheckControllerOptions, *, clock: Callable[[], float] = time.perf_counter) -> ControllerReport:
    """Check the controller as ``hylos-sim check-controller`` does. ``clock``: seconds, read around
    each step for the step-time check (a test gives a fake one). Bad input (a class that cannot be
    imported, a scenario that cannot be loaded) raises a :class:`HylosError`."""
    from ..data import scenario_path
    from ..gating.controller_check import check_controller, report
    from ..scenario import load_scenario

    sc = load_scenario(scenario_path(str(opts.scenario)), dict(opts.overrides))
    heading, checks = check_controller(opts.controller, sc, clock=clock)
    text, code = report(heading, checks)
    return ControllerReport(text, code, tuple(checks))


def command(args: argparse.Namespace, *, clock: Callable[[], float] = time.perf_counter) -> int:
    """Print the report; the exit code. ``clock``: as :func:`check_controller_command` takes it."""
    result = check_controller_command(check_controller_options(args), clock=clock)
    print(result.text)
    return result.exit_code

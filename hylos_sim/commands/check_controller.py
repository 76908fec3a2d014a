"""``hylos-sim check-controller``: a controller class against the port (docs/extending.md)."""

from __future__ import annotations

from .common import parse_overrides


def command(args) -> int:
    from ..gating.controller_check import check_controller, report
    from ..data import scenario_path
    from ..scenario import load_scenario

    sc = load_scenario(scenario_path(args.scenario), parse_overrides(args.set))
    text, code = report(*check_controller(args.controller, sc))
    print(text)
    return code

"""An external controller's cost: paper_slopes with the paper's controller in this process and
served by the Python client in its own process (docs/protocol.md), in one run.

    python benchmarks/bench_external.py [--scenario paper_slopes] [--repeats 3] [--transport unix]

The two run in alternation (which goes first swapped at every repeat), each a fresh Simulation
built and run to its end; the figure is the ratio of their simulated-time rates (in process /
out of process wall time, median over the repeats; 1.0: no cost), whole runs (the client's start
and handshake included) and the loop alone (from the first tick's end). The round trip per tick,
MEASUREMENT sent to TARGETS read (the client's controller step included), is given as its median
and 99th percentile over every tick of every repeat. Both runs are checked to be bit-identical.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

import numpy as np

from hylos_sim import Simulation
from hylos_sim.data import scenario_path
from hylos_sim.scenario import load_scenario
from hylos_sim.version import versions

PAPER = "hylos_sim.control.paper:PaperController"


def one(path, overrides: dict) -> tuple[float, float, Simulation, object]:
    """(whole wall s, loop wall s after the first tick, the simulation, its result)."""
    t0 = time.perf_counter()
    sim = Simulation(load_scenario(path, overrides))
    first: list[float] = []

    def tick(s):
        if not first:
            first.append(time.perf_counter())

    result = sim.run(tick)
    t1 = time.perf_counter()
    assert result.error is None, result.error
    return t1 - t0, t1 - first[0], sim, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_slopes")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--transport", default="unix", choices=("unix", "tcp"))
    args = ap.parse_args()
    path = scenario_path(args.scenario)
    external = {"controller.external": f"{shlex.quote(sys.executable)} -m hylos_sim.remote {PAPER}",
                "controller.external_transport": args.transport}
    whole, loop, trips, extra = [], [], [], []
    for k in range(args.repeats):
        order = [("in", {}), ("out", external)]
        if k % 2:
            order.reverse()
        got = {name: one(path, ov) for name, ov in order}
        (w_in, l_in, _, r_in), (w_out, l_out, sim, r_out) = got["in"], got["out"]
        same = np.array_equal(r_in.ticks.array("targets"), r_out.ticks.array("targets")) and all(
            np.array_equal(r_in.metrics[m], r_out.metrics[m], equal_nan=True) for m in r_in.metrics)
        whole.append(w_in / w_out)
        loop.append(l_in / l_out)
        trips += sim.controller.round_trips
        extra.append((l_out - l_in) / len(sim.controller.round_trips))
        print(f"repeat {k}: in process {w_in:.2f} s, out of process {w_out:.2f} s (ratio {w_in / w_out:.3f}; "
              f"loop alone {l_in / l_out:.3f}); bit-identical: {same}", flush=True)
    us = np.array(trips) * 1e6
    sim_s = r_in.metrics["sim_time_s"]
    print(f"{args.scenario}: {sim_s:g} s simulated, {len(trips) // args.repeats} ticks, {args.repeats} repeats, "
          f"{args.transport} socket")
    print(f"rate out of process / in process: {np.median(whole):.3f} whole run, {np.median(loop):.3f} loop alone (median)")
    print(f"round trip per tick: median {np.median(us):.0f} us, p99 {np.percentile(us, 99):.0f} us "
          f"(the client's controller step included); out of process costs {np.median(extra) * 1e6:.0f} us "
          "a tick more (median over the repeats)")
    print("versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()))


if __name__ == "__main__":
    main()

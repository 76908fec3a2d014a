"""``hylos-sim check`` throughput against the machine's physics ceiling, both measured in this run
(target: >= 0.75).

    python benchmarks/bench_check.py [--seeds 2] [--repeats 3] [SCENARIO ...]

End to end: ``hylos-sim check --no-rrd --quiet`` in a fresh interpreter (start-up, imports, worker
processes, model compiles, the runs, the judgement), on the wall clock: simulated seconds per wall
second. The ceiling: every core running bare ``mj_step`` on the same runs, the robot's physics
alone (``bench_sweep.replay``: each run's targets recorded once, replayed from its start state, one
process per core). The two alternate; each repeat's ratio pairs a check with the mean of the
ceilings just before and after it, and the median of those ratios is the figure.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import time

import numpy as np

import bench_sweep as bs
from hylos_sim.gating.check import prepare
from hylos_sim.campaign.batches import cores


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", help="default: every shipped scenario")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    n_cores = cores()
    checks = prepare(args.scenarios, args.seeds, {})
    points = [(c.path, c.point(k)) for c in checks for k in c.seeds]
    sim_seconds = sum(c.scenario.run.duration * len(c.seeds) for c in checks)
    print(f"hylos-sim check: {len(checks)} scenario(s) x {args.seeds} seed(s) = {len(points)} runs, {sim_seconds:g} "
          f"simulated s, on {n_cores} cores; recording the targets for the ceiling ...", flush=True)
    bs.record(points)
    pool = mp.get_context("fork").Pool(n_cores)
    pool.map(abs, range(n_cores))
    cmd = [sys.executable, "-m", "hylos_sim", "check", *args.scenarios, "--seeds", str(args.seeds), "--no-rrd", "--quiet"]
    rows = []
    before = bs.ceiling(pool, n_cores, True, sim_seconds)
    for k in range(args.repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, env={**os.environ})  # exit 1 would be a broken gate: timed all the same
        wall = time.perf_counter() - t0
        after = bs.ceiling(pool, n_cores, True, sim_seconds)
        ceil = 0.5 * (before + after)
        rows.append((sim_seconds / wall, ceil, wall))
        print(f"  repeat {k}: check {sim_seconds / wall:5.1f} sim-s/s ({wall:.1f} s wall); ceiling {ceil:5.1f} "
              f"({before:.1f} before, {after:.1f} after); ratio {sim_seconds / wall / ceil:.3f}", flush=True)
        before = after
    pool.close()
    r = np.array(rows)
    print(f"median over {args.repeats}: check {np.median(r[:, 0]):.1f} sim-s/s ({np.median(r[:, 2]):.1f} s wall) against "
          f"a ceiling of {np.median(r[:, 1]):.1f} ({n_cores} cores x bare mj_step, the robot's physics alone)")
    print(f"  check / ceiling: {np.median(r[:, 0] / r[:, 1]):.3f}  (target 0.75)")


if __name__ == "__main__":
    main()

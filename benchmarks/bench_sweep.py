"""A sweep of N runs on one worker against two, on the embedded Dask cluster (target: >= 1.8x).

    python benchmarks/bench_sweep.py [--runs 8] [--seconds 40] [--repeats 3]

Cluster start-up is timed apart from the runs. The two clusters run the sweep in turn, ``repeats``
times each, and the best time of each counts: single wall timings on this shared machine move by
tens of per cent (one run measured 1.69x, the next 2.26x, which two cores cannot give).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from hylos_sim.scenario import SCENARIO_DIR
from hylos_sim.sweep import SweepRun, load_sweep, local_executor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=40.0, help="simulated seconds a run (paper_irregular is 40 s)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "s.toml"
        f.write_text(f'[sweep]\nscenario = "{SCENARIO_DIR / "paper_irregular.toml"}"\n'
                     f'[fixed]\n"run.duration" = {args.seconds}\n[vary]\n"terrain.seed" = {{ range = [0, {args.runs}] }}\n')
        spec = load_sweep(f)
        clusters, up = {}, {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            clusters[workers] = local_executor(workers)
            clusters[workers][0].submit(sum, [1]).result()  # the workers are up
            up[workers] = time.perf_counter() - t0
        times = {1: [], 2: []}
        try:
            for k in range(args.repeats):
                for workers, (executor, _) in clusters.items():
                    t1 = time.perf_counter()
                    rows = SweepRun(spec, Path(tmp) / f"w{workers}-{k}").execute(executor)
                    times[workers].append(time.perf_counter() - t1)
                    assert all(r["error"] is None for r in rows)
        finally:
            for executor, close in reversed(list(clusters.values())):  # last first: each restores the log level
                executor.shutdown(wait=False)
                close()
        for workers in (1, 2):
            print(f"{workers} worker(s): {args.runs} runs of {args.seconds:g} s in {min(times[workers]):.2f} s, best of "
                  f"{args.repeats} ({', '.join(f'{t:.2f}' for t in times[workers])}; cluster start {up[workers]:.2f} s)")
        print(f"speed-up with 2 workers: {min(times[1]) / min(times[2]):.2f}x")


if __name__ == "__main__":
    main()

"""A sweep of N runs on one worker against two, on the embedded Dask cluster (target: >= 1.8x).

    python benchmarks/bench_sweep.py [--runs 8] [--seconds 20]

Cluster start-up is timed apart from the runs.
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
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "s.toml"
        f.write_text(f'[sweep]\nscenario = "{SCENARIO_DIR / "paper_irregular.toml"}"\n'
                     f'[fixed]\n"run.duration" = {args.seconds}\n[vary]\n"terrain.seed" = {{ range = [0, {args.runs}] }}\n')
        spec = load_sweep(f)
        times = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            executor, close = local_executor(workers)
            executor.submit(sum, [1]).result()  # the workers are up
            up = time.perf_counter() - t0
            t1 = time.perf_counter()
            rows = SweepRun(spec, Path(tmp) / f"w{workers}").execute(executor)
            times[workers] = time.perf_counter() - t1
            executor.shutdown(wait=False)
            close()
            assert all(r["error"] is None for r in rows)
            print(f"{workers} worker(s): {args.runs} runs of {args.seconds:g} s in {times[workers]:.2f} s "
                  f"(cluster start {up:.2f} s)")
        print(f"speed-up with 2 workers: {times[1] / times[2]:.2f}x")


if __name__ == "__main__":
    main()

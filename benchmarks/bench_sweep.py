"""Sweep throughput against the machine's ceiling, both measured in this run (target: >= 0.75 end to end).

    python benchmarks/bench_sweep.py [--runs 8] [--seconds 40] [--repeats 3] [--batch N] [--workers N]

End to end: ``hylos-sim sweep`` in a fresh interpreter (start-up, imports, worker processes, model
compiles, the runs, the results table), timed on the wall clock: simulated seconds per wall second.

The ceiling: every core running bare ``mj_step`` on the same runs (the targets of each run,
recorded once beforehand, replayed from its start state, one process per core), simulated
seconds per wall second. Two ceilings: the robot's physics alone (no probes, no unread sensors,
every sensor of the robot at every step: the figure), and the project's model stepped as the
sweep steps it (robot + probes, MuJoCo's sensor stage on only where read).

The two alternate, ``repeats`` times; each repeat's ratio pairs a sweep with the mean of the
ceilings measured just before and just after it, and the median of those ratios is the figure
(the machine is shared: single timings move by tens of per cent, and the ceiling on both sides
of a sweep follows the machine's drift through it).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from hylos_sim.scenario import load_scenario
from hylos_sim import Simulation
from hylos_sim.plant.model import build_model
from hylos_sim.plant.sampling import SENSORS_OFF
from hylos_sim.scenario import SCENARIO_DIR
from hylos_sim.campaign.batches import cores

SCENARIO = SCENARIO_DIR / "paper_irregular.toml"
_RUNS: list = []  # (model, bare model, start state, targets, steps): inherited by the forked replays


def record(points: list[dict], scenario: Path | None = None) -> None:
    """Run each point once and keep what a replay needs; a point may name its own scenario file
    (``("path", overrides)``), else ``scenario`` (default: paper_irregular)."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    for p in points:
        path, p = p if isinstance(p, tuple) else (scenario or SCENARIO, p)
        sim = Simulation(load_scenario(path, p))
        start = np.empty(mujoco.mj_stateSize(sim.model, spec))
        mujoco.mj_getState(sim.model, sim.data, start, spec)
        sim.run()
        r = sim.scenario.run
        bare = build_model(sim.terrain, r.physics_dt, r.steps_per_sample, r.samples_per_control, probes=False)
        _RUNS.append((sim.model, bare, start, sim.ticks.targets[: sim.tick].copy(), sim.segments, sim.idx.ctrl))


def replay(args: tuple[list[int], bool]) -> float:
    """Bare mj_step through runs ``ks`` (their recorded targets); wall seconds."""
    ks, robot_only = args
    t0 = time.perf_counter()
    for k in ks:
        model, bare, start, targets, segments, ctrl = _RUNS[k]
        m = bare if robot_only else model
        d = mujoco.MjData(m)
        if robot_only:  # the same state, without the probes' histories; every sensor at every step
            full = mujoco.MjData(model)
            mujoco.mj_setState(model, full, start, mujoco.mjtState.mjSTATE_INTEGRATION)
            d.qpos[:], d.qvel[:], d.ctrl[:], d.act[:], d.time = full.qpos, full.qvel, full.ctrl, full.act, full.time
            d.qacc_warmstart[:] = full.qacc_warmstart
            segments = [(n, True, write) for n, _, write in segments]
        else:  # as the loop steps it: sensors on only where read
            mujoco.mj_setState(m, d, start, mujoco.mjtState.mjSTATE_INTEGRATION)
        flags = int(m.opt.disableflags)
        for tg in targets:
            for n, on, write in segments:
                if write:
                    d.ctrl[ctrl] = tg
                m.opt.disableflags = flags if on else flags | SENSORS_OFF
                if n:
                    mujoco.mj_step(m, d, n)
        m.opt.disableflags = flags
    return time.perf_counter() - t0


def ceiling(pool, n_cores: int, robot_only: bool, sim_seconds: float) -> float:
    shares = [list(range(i, len(_RUNS), n_cores)) for i in range(n_cores)]
    t0 = time.perf_counter()
    list(pool.map(replay, [(s, robot_only) for s in shares if s]))
    return sim_seconds / (time.perf_counter() - t0)


def sweep_wall(f: Path, out: Path, n_cores: int, extra: list[str]) -> float:
    """Wall seconds of ``hylos-sim sweep`` on the first ``n_cores`` CPUs only (its worker processes
    and batch threads inherit the affinity, and the sweep plans for the cores it may use)."""
    cpus = sorted(os.sched_getaffinity(0))[:n_cores]
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hylos_sim", "sweep", str(f), "--out", str(out), "--quiet", *extra], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ},
                   preexec_fn=lambda: os.sched_setaffinity(0, cpus))
    return time.perf_counter() - t0


def scaling(f: Path, tmp: Path, runs: int, seconds: float, n_cores: int, repeats: int, extra: list[str]) -> None:
    """How the sweep grows with cores, from parts measured here on 1 core and on every core (CPU
    affinity): the part that is not the runs (the same sweep at 0.2 s a run: start-up, point
    checks, workers, results) and a run's cost with one core busy and with every core busy (the
    full sweep less that part, per run a core). The model for n cores: that part plus the runs of
    the busiest core, ceil(runs / n) of them at the every-core cost: a simulation, not a
    measurement beyond the cores of this machine (it assumes a core is as slow with n busy as
    with all of this machine's)."""
    extra = [x for i, x in enumerate(extra) if x != "--workers" and (i == 0 or extra[i - 1] != "--workers")]
    short = tmp / "short.toml"
    text = f.read_text()
    assert f'"run.duration" = {seconds}' in text
    short.write_text(text.replace(f'"run.duration" = {seconds}', '"run.duration" = 0.2'))
    walls: dict[tuple[str, int], list[float]] = {}
    for k in range(repeats):
        for n in (1, n_cores):
            for name, sweep in (("full", f), ("short", short)):
                walls.setdefault((name, n), []).append(sweep_wall(sweep, tmp / f"{name}{n}_{k}", n, extra))
    w = {key: float(np.median(v)) for key, v in walls.items()}
    fixed = {n: w[("short", n)] for n in (1, n_cores)}
    per_run = {n: (w[("full", n)] - fixed[n]) / math.ceil(runs / n) for n in (1, n_cores)}  # a core's cost per run
    print(f"\nscaling (medians of {repeats}; CPU affinity): the sweep on 1 core {w[('full', 1)]:.2f} s, on {n_cores} cores "
          f"{w[('full', n_cores)]:.2f} s: speed-up {w[('full', 1)] / w[('full', n_cores)]:.2f}x")
    print(f"  besides the runs (the same sweep at 0.2 s a run): {fixed[1]:.2f} s on 1 core, {fixed[n_cores]:.2f} s on {n_cores}")
    print(f"  a run ({seconds:g} s) on a core: {per_run[1]:.2f} s with one core busy, {per_run[n_cores]:.2f} s with {n_cores} "
          f"busy ({per_run[n_cores] / per_run[1]:.2f}x: the cores slow each other on this host)")
    print(f"  model on n cores: {fixed[n_cores]:.2f} s + ceil(runs / n) x {per_run[n_cores]:.2f} s, the cores as slow as "
          f"with {n_cores} busy (a simulation beyond {n_cores} cores, not a measurement):")
    for count in (runs, 8 * runs):
        for n in (1, n_cores, 4, 8, 16):
            if n == 1:
                wall = fixed[1] + count * per_run[1]
            else:
                wall = fixed[n_cores] + math.ceil(count / n) * per_run[n_cores]
            ideal = count * seconds / (n * seconds / per_run[1])  # n cores at the one-busy-core speed, nothing else
            print(f"    {count:3d} runs, {n:2d} cores: {wall:6.2f} s, {count * seconds / wall:6.1f} sim-s/s, "
                  f"{ideal / wall:.2f} of n x one core's runs")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=40.0, help="simulated seconds a run (paper_irregular is 40 s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batch", type=int, help="passed to hylos-sim sweep --batch")
    ap.add_argument("--workers", type=int, help="passed to hylos-sim sweep --workers")
    ap.add_argument("--scaling", action="store_true", help="also the sweep on 1 core and on every core, "
                    "the part besides the runs, and a model of more cores")
    args = ap.parse_args()
    n_cores = cores()
    points = [{"run.duration": args.seconds, "terrain.seed": k} for k in range(args.runs)]
    sim_seconds = args.runs * args.seconds
    print(f"{args.runs} runs of paper_irregular, {args.seconds:g} s each, on {n_cores} cores; recording the targets "
          "for the ceiling ...", flush=True)
    record(points)
    pool = mp.get_context("fork").Pool(n_cores)
    pool.map(abs, range(n_cores))
    extra = (["--batch", str(args.batch)] if args.batch else []) + (["--workers", str(args.workers)] if args.workers else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "s.toml"
        f.write_text(f'[sweep]\nscenario = "{SCENARIO}"\n[fixed]\n"run.duration" = {args.seconds}\n'
                     f'[vary]\n"terrain.seed" = {{ range = [0, {args.runs}] }}\n')
        def ceilings() -> np.ndarray:
            return np.array([ceiling(pool, n_cores, False, sim_seconds), ceiling(pool, n_cores, True, sim_seconds)])

        before = ceilings()
        for k in range(args.repeats):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hylos_sim", "sweep", str(f), "--out", str(Path(tmp) / f"o{k}"),
                            "--quiet", *extra], check=True, stdout=subprocess.DEVNULL, env={**os.environ})
            rate = sim_seconds / (time.perf_counter() - t0)
            after = ceilings()
            c_model, c_robot = 0.5 * (before + after)  # the ceiling on either side of the sweep
            rows.append((rate, c_model, c_robot))
            print(f"  repeat {k}: sweep end to end {rate:5.1f} sim-s/s; ceiling {c_model:5.1f} (project's model), "
                  f"{c_robot:5.1f} (robot alone; {before[1]:.1f} before, {after[1]:.1f} after); ratios "
                  f"{rate / c_model:.3f}, {rate / c_robot:.3f}", flush=True)
            before = after
        if args.scaling and n_cores > 1:
            scaling(f, Path(tmp), args.runs, args.seconds, n_cores, args.repeats, extra)
    pool.close()
    r = np.array(rows)
    print(f"median over {args.repeats} repeats: sweep end to end {np.median(r[:, 0]):.1f} sim-s/s against a ceiling of "
          f"{np.median(r[:, 2]):.1f} ({n_cores} cores x bare mj_step, the robot's physics alone)")
    print(f"  sweep / ceiling (robot's physics alone): {np.median(r[:, 0] / r[:, 2]):.3f}  (target 0.75)")
    print(f"  sweep / ceiling (project's model, stepped as the loop steps it): {np.median(r[:, 0] / r[:, 1]):.3f}")


if __name__ == "__main__":
    main()

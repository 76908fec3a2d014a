"""Physics speed per terrain, and the closed loop's real-time factor next to bare mj_step.

Prints ratios measured in this one run (the machine is shared: compare within a run, not across).

    python benchmarks/bench_loop.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from hylos_sim import Simulation
from hylos_sim.scenario import SCENARIO_DIR

TERRAINS = ["flat", "paper_course", "irregular", "uphill_15", "side_slope_15", "steps", "obstacles"]


def bare_rate(sim: Simulation, steps: int) -> float:
    """mj_step alone, in chunks of one control period, on the scenario's model and state."""
    m, d = sim.model, sim.data
    n = sim.scenario.run.steps_per_control
    t0 = time.perf_counter()
    for _ in range(steps // n):
        mujoco.mj_step(m, d, nstep=n)
    return (steps // n) * n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per measurement")
    args = ap.parse_args()
    base = SCENARIO_DIR / "flat_line.toml"
    print(f"bare mj_step per terrain (physics_dt 1 ms, {args.seconds:g} s simulated, robot driving the path):")
    print(f"  {'terrain':<15} {'cells':>8} {'steps/s':>9} {'x real time':>12}")
    for name in TERRAINS:
        sim = Simulation.from_file(base, {"terrain": {"name": name}, "start.x": -1.0, "path.length": 1.0})
        for _ in range(20):
            sim.step_control()
        rate = bare_rate(sim, int(args.seconds / sim.scenario.run.physics_dt))
        print(f"  {name:<15} {sim.model.hfield_nrow[0] * sim.model.hfield_ncol[0]:>8} {rate:>9.0f} {rate * sim.scenario.run.physics_dt:>11.1f}x")

    print("\nclosed loop (sensors + controller + ground truth, no recording) vs bare mj_step, interleaved:")
    print("  each 1 s chunk is run twice from the same MuJoCo state: bare mj_step, then the closed loop")
    sc = SCENARIO_DIR / "paper_slopes.toml"
    loop = Simulation.from_file(sc, {"run.duration": args.seconds})
    m, d = loop.model, loop.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    ticks = int(loop.scenario.run.control_rate)
    n = loop.scenario.run.steps_per_control
    bare_t = loop_t = bare_w = loop_w = 0.0
    while loop.tick < loop.n_ticks:
        mujoco.mj_getState(m, d, state, spec)
        w0, t0 = time.perf_counter(), time.thread_time()
        for _ in range(ticks):
            mujoco.mj_step(m, d, nstep=n)
        bare_t += time.thread_time() - t0
        bare_w += time.perf_counter() - w0
        mujoco.mj_setState(m, d, state, spec)
        w0, t0 = time.perf_counter(), time.thread_time()
        for _ in range(ticks):
            if not loop.step_control():
                break
        loop_t += time.thread_time() - t0
        loop_w += time.perf_counter() - w0
    print(f"  paper_slopes {args.seconds:g} s, CPU time of this thread: bare mj_step {args.seconds / bare_t:.1f}x real time, "
          f"closed loop {args.seconds / loop_t:.1f}x, ratio {bare_t / loop_t:.2f}")
    print(f"  (wall time, which the machine's other load moves: bare {args.seconds / bare_w:.1f}x, "
          f"closed loop {args.seconds / loop_w:.1f}x, ratio {bare_w / loop_w:.2f})")

    # how much of the gap is physics: bare mj_step from the start, with constant targets and with
    # the loop's own targets replayed tick by tick
    print("\nthe physics share of the gap: bare mj_step over the same run, from the same start:")
    targets = loop.ticks.array("targets")
    replay = Simulation.from_file(sc, {"run.duration": args.seconds})
    m2, d2 = replay.model, replay.data
    full = mujoco.mjtState.mjSTATE_INTEGRATION  # includes ctrl: every pass starts from the same targets
    start = np.zeros(mujoco.mj_stateSize(m2, full))
    mujoco.mj_getState(m2, d2, start, full)
    cost, iterations = {}, {}
    for _ in range(3):  # alternating repeats, best of each: the machine is shared
        for label, use in (("constant targets", False), ("the loop's targets replayed", True)):
            mujoco.mj_setState(m2, d2, start, full)
            iters, t0 = 0, time.thread_time()
            for k in range(len(targets)):
                if use:
                    d2.ctrl[replay.idx.ctrl] = targets[k]
                for _ in range(10):
                    mujoco.mj_step(m2, d2, nstep=n // 10)
                    iters += d2.solver_niter[0]
            cost[label] = min(cost.get(label, np.inf), time.thread_time() - t0)
            iterations[label] = iters / (len(targets) * 10)
    for label in cost:
        print(f"  {label}: {args.seconds / cost[label]:.1f}x real time, {iterations[label]:.2f} solver iterations a step")
    ceiling = cost["constant targets"] / cost["the loop's targets replayed"]
    print(f"  a closed loop with no software cost at all would score {ceiling:.2f} against constant targets")

    print("\nthe controller's compute per tick against its budget (one control period):")
    ctrl = loop.controller
    meas = loop.sensors.read(loop.data, loop.idx)
    per = []
    for _ in range(2000):
        t0 = time.perf_counter()
        ctrl.step(meas)
        per.append(time.perf_counter() - t0)
    per = np.array(per)
    budget = 1.0 / loop.scenario.run.control_rate
    print(f"  mean {per.mean() * 1e6:.0f} us, p99 {np.percentile(per, 99) * 1e6:.0f} us, max {per.max() * 1e6:.0f} us: "
          f"{per.mean() / budget:.4f} of the {budget * 1e3:.0f} ms budget (p99 {np.percentile(per, 99) / budget:.4f})")


if __name__ == "__main__":
    main()

"""The plant's figures on a scenario run (default paper_slopes at its own speed), models/README.md.

Printed: the inclinometer's error (what the controller read, ``ticks.measured``, against the true
attitude at the tick), the time with a wheel unloaded (normal force 0) and with a wheel more than
1 mm off the ground (the wheel sphere's distance to the local ground plane, from the truth log),
the fraction of samples the hip and knee actuators sit at their torque limit, the energy, the max
pitch and roll errors, and the loop's physics steps per second.

    python benchmarks/bench_plant.py [scenario.toml] [--condim 3|6] [--stiffness N/m] [--damping N s/m]
                                     [--repeat N] [--set key=value]

``--condim`` overrides the wheels' contact dimension in the compiled model (the cost of condim 6
against 3), ``--stiffness`` / ``--damping`` the legs' suspension (``set_compliance``; 0: rigid);
``--repeat`` runs N times and reports the best steps/s (the machine is shared).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hylos_sim import Simulation, load_scenario
from hylos_sim.control.kinematics import LEGS
from hylos_sim.sim.metrics import after_settle, platform_angles
from hylos_sim.sim import simulation
from hylos_sim.plant.model import build_model, joint_names, set_compliance

OFF_GROUND_M = 1e-3
AT_LIMIT = 0.99  # |force| >= 99 % of the force range counts as at the limit


def figures(sim: Simulation, result) -> dict[str, float]:
    sc = sim.scenario
    log, ticks = sim.truth, sim.ticks
    dt = 1.0 / sc.run.sample_rate
    t = log.time[: log.n]
    after = after_settle(t, sc.bounds.settle_time)
    out: dict[str, float] = {}

    # inclinometer: the tick's reading against the true attitude at the tick's start (the first sample)
    tt = ticks.array("time")
    rows = np.searchsorted(t, tt - 1e-9)
    rows = rows[rows < log.n]
    _, psi, phi = platform_angles(log.xmat[rows])
    meas = ticks.array("measured")[: len(rows)]
    keep = after_settle(tt[: len(rows)], sc.bounds.settle_time)
    e_phi = np.degrees(np.abs(meas[keep, 0] - phi[keep]))
    e_psi = np.degrees(np.abs(meas[keep, 1] - psi[keep]))
    out["incl_roll_err_max_deg"], out["incl_roll_err_rms_deg"] = e_phi.max(), np.sqrt(np.mean(e_phi ** 2))
    out["incl_pitch_err_max_deg"], out["incl_pitch_err_rms_deg"] = e_psi.max(), np.sqrt(np.mean(e_psi ** 2))

    # wheels: unloaded, and off the ground (distance of the sphere to the local ground plane)
    fn = log.normal_force()[after]
    out["unloaded_time_s"] = float(np.any(fn <= 0.0, axis=1).sum() * dt)
    out["unloaded_wheel_s"] = float((fn <= 0.0).sum() * dt)  # summed over the four wheels
    wp = log.wheel_pos[: log.n][after]
    h = sim.terrain.height(wp[..., 0], wp[..., 1])
    n = sim.terrain.normal(wp[..., 0], wp[..., 1])
    gap = (wp[..., 2] - h) * n[..., 2] - sim.params.rw[None, :]
    out["off_ground_time_s"] = float(np.any(gap > OFF_GROUND_M, axis=1).sum() * dt)
    out["gap_max_mm"] = float(gap.max() * 1e3)
    out["sinkage_mean_mm"] = float(-np.mean(gap[fn > 0]) * 1e3) if (fn > 0).any() else float("nan")

    # hip and knee actuators at their torque limit
    names = joint_names()
    m = sim.model
    force = log.act_force[: log.n][after]
    for j in ("alpha", "beta"):
        cols = [names.index(f"{leg}_{j}") for leg in LEGS]
        lim = np.array([m.actuator(names[c]).forcerange[1] for c in cols])
        sat = np.abs(force[:, cols]) >= AT_LIMIT * lim
        out[f"{j}_at_limit_frac"] = float(sat.mean())
        out[f"{j}_torque_max_nm"] = float(np.abs(force[:, cols]).max())
    legs = [names.index(f"{leg}_{j}") for leg in LEGS for j in ("alpha", "beta")]
    lim = np.array([m.actuator(names[c]).forcerange[1] for c in legs])
    out["any_leg_at_limit_frac"] = float((np.abs(force[:, legs]) >= AT_LIMIT * lim).any(axis=1).mean())

    mets = result.metrics
    for k in ("pitch_error_max_deg", "roll_error_max_deg", "energy_j", "energy_per_m_jpm", "airborne_time_s",
              "lift_time_s", "load_imbalance_rms", "normal_force_p5_ratio", "hip_saturation_frac",
              "knee_saturation_frac", "cross_track_max_m", "tilt_ratio", "sim_time_s"):
        out[k] = mets[k]
    out["steps_per_s"] = sim.time / m.opt.timestep / result.wall_time
    return out


def plant_variant(condim: int | None = None, suspension: tuple[float, float] | None = None) -> None:
    """Make the scenarios' models with the wheels' ``condim`` and the legs' (stiffness, damping)
    overridden (None: the model's own), by wrapping the simulation's build_model."""
    simulation.MODELS.clear()

    def build(*args, **kw):
        m = build_model(*args, **kw)
        if condim is not None:
            for leg in LEGS:
                m.geom(f"{leg}_wheel_collision").condim = condim
        if suspension is not None:
            set_compliance(m, *suspension)
        return m

    simulation.build_model = build


def accelerometer_budget(sim: Simulation) -> dict[str, float]:
    """Why an accelerometer-only inclinometer errs: the same 5 Hz low-pass run offline on the truth
    log's specific force, split into its gravity part (the filter's lag on the true tilt) and its
    acceleration part (the platform's own acceleration, which no accelerometer can tell from tilt).

    Per sample f = R^T ((v_k - v_(k-1)) / dt + g) (the integrating ADC's reading), filtered with the
    scenario's cut-off. Returns the max errors of tilt(LP f) and tilt(LP R^T g) against the truth,
    and the largest low-passed acceleration in R's x-y plane at the worst sample (as an angle,
    atan(a / g)).
    """
    sc = sim.scenario
    log = sim.truth
    dt = 1.0 / sc.run.sample_rate
    keep = np.exp(-2 * np.pi * sc.sensors.inclinometer.cutoff_hz * dt)
    t = log.time[: log.n]
    R = log.xmat[: log.n]
    v = log.qvel[: log.n, sim.idx.root_qvel: sim.idx.root_qvel + 3]
    g = np.array([0.0, 0.0, 9.81])
    acc = np.vstack([np.zeros((1, 3)), np.diff(v, axis=0) / dt])
    f_acc = np.einsum("nji,nj->ni", R, acc)  # R^T a
    f_g = np.einsum("nji,j->ni", R, g)  # R^T g
    from scipy.signal import lfilter  # noqa: PLC0415 (a benchmark's dependency only)

    def lp(x):
        zi = (keep * x[0])[None, :]
        return lfilter([1 - keep], [1, -keep], x, axis=0, zi=zi)[0]
    lp_acc, lp_g = lp(f_acc), lp(f_g)
    _, psi, phi = platform_angles(R)

    def tilt(f):
        return np.arctan2(f[:, 1], f[:, 2]), np.arctan2(-f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    after = after_settle(t, sc.bounds.settle_time)
    out = {}
    for name, f in (("all", lp_acc + lp_g), ("gravity_only", lp_g)):
        ph, ps = tilt(f)
        out[f"{name}_roll_err_max_deg"] = float(np.degrees(np.abs(ph - phi)[after]).max())
        out[f"{name}_pitch_err_max_deg"] = float(np.degrees(np.abs(ps - psi)[after]).max())
    ph, ps = tilt(lp_acc + lp_g)
    worst = int(np.flatnonzero(after)[np.argmax(np.abs(ps - psi)[after])])
    out["worst_pitch_time_s"] = float(t[worst])
    out["lp_accel_x_at_worst_mps2"] = float(lp_acc[worst, 0])
    out["lp_accel_x_as_angle_deg"] = float(np.degrees(np.arctan2(abs(lp_acc[worst, 0]), 9.81)))
    out["lp_accel_xy_max_mps2"] = float(np.hypot(lp_acc[after, 0], lp_acc[after, 1]).max())
    return out


def run_once(path: str, overrides: dict | None = None):
    sim = Simulation(load_scenario(path, overrides))
    res = sim.run()
    if not res.ok:
        print("run stopped:", res.error)
    return sim, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="scenarios/paper_slopes.toml")
    ap.add_argument("--condim", type=int, choices=(1, 3, 4, 6), default=None)
    ap.add_argument("--stiffness", type=float, default=None, help="suspension N/m (0: rigid legs)")
    ap.add_argument("--damping", type=float, default=None, help="suspension N s/m")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--explain", action="store_true", help="also print the accelerometer error budget (accelerometer_budget)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override, e.g. run.duration=20")
    args = ap.parse_args()
    over = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        try:
            over[k] = float(v)
        except ValueError:
            over[k] = {"true": True, "false": False}.get(v, v)
    susp = None
    if args.stiffness is not None or args.damping is not None:
        m0 = build_model(None, 0.001)
        k0, c0 = float(m0.joint("fl_susp").stiffness[0]), float(m0.dof_damping[m0.joint("fl_susp").dofadr[0]])
        susp = (k0 if args.stiffness is None else args.stiffness, c0 if args.damping is None else args.damping)
    plant_variant(args.condim, susp)
    best = None
    rates = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        sim, res = run_once(args.scenario, over or None)
        f = figures(sim, res)
        rates.append(f["steps_per_s"])
        best = f if best is None else best
        print(f"# run: {time.perf_counter() - t0:.1f} s wall, {f['steps_per_s']:.0f} steps/s")
    best["steps_per_s"] = max(rates)
    wheel = sim.model.geom("fl_wheel_collision")
    m = sim.model
    try:
        j = m.joint("fl_susp")
        susp_txt = (f"suspension {m.jnt_stiffness[j.id]:g} N/m, {m.dof_damping[j.dofadr[0]]:g} N s/m"
                    + (" (locked)" if m.eq_active0[m.equality("fl_susp_lock").id] else ""))
    except KeyError:
        susp_txt = "no suspension"
    print(f"scenario {args.scenario}, wheel condim {int(wheel.condim[0])}, "
          f"solref {wheel.solref.round(4).tolist()}, priority {int(wheel.priority[0])}, {susp_txt}")
    for k, v in best.items():
        print(f"{k:26s} {v:12.4f}")
    if args.explain:
        print("# accelerometer error budget (5 Hz low-pass offline on the truth log's specific force):")
        for k, v in accelerometer_budget(sim).items():
            print(f"{k:26s} {v:12.4f}")


if __name__ == "__main__":
    main()

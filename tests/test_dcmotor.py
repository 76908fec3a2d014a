"""The servos as MuJoCo DC motors (``plant.servo = "dcmotor"``), tested against the physics.

The expected figures come from the motors' and gears' datasheet figures (models/servos.toml, read
here as plain numbers), never from the code under test: the torque-speed line at the gear output
is V / (N kM) at no load and eta N kM V / R at stall; the winding heats to P R_th with the
winding's time constant. The servos run on a bench (one hinge carrying the compiled robot's
actuator, its armature and its joint's inertia) or on the standing robot.
"""

from __future__ import annotations

import math
import tomllib

import mujoco
import numpy as np
import pytest

from hylos_sim.config import ConfigError
from hylos_sim.plant.config import PlantConfig
from hylos_sim.plant.model import SERVOS_TOML, build_model, joint_inertia, joint_names, robot_params
from hylos_sim.plant.dcmotor import electrical_power, winding_temperature

with open(SERVOS_TOML, "rb") as _f:
    FIG = tomllib.load(_f)
V = FIG["supply"]["voltage"]


def datasheet(cls: str) -> dict:
    """The class's motor and gear figures, and the line they give at the gear output."""
    j = FIG["joint"][cls]
    mo = FIG["motor"][j["motor"]]
    n, eta, km, r = j["ratio"], j["efficiency"], mo["torque_constant"], mo["resistance"]
    i_max = j["current_limit"] * mo["nominal_torque"] / km
    return {"n": n, "eta": eta, "km": km, "r": r, "w0": V / (n * km), "stall": eta * n * km * V / r,
            "limit": eta * n * km * i_max, "i_max": i_max, "rth": mo["thermal_resistance_winding"],
            "tau_th": mo["thermal_time_constant_winding"]}


def dc_model(**plant):
    return build_model(None, 0.001, plant=PlantConfig(servo="dcmotor", **plant))


def bench(m: mujoco.MjModel, name: str, lock: bool = False):
    """One hinge driven by the compiled robot's actuator ``name`` (its dcmotor parameters, limits
    and armature), with the link inertia the actuator's joint has at home; ``lock``: the hinge held
    still by an equality (a stalled motor)."""
    a = m.actuator(name)
    dof = m.joint(name).dofadr[0]
    link = joint_inertia(m, name) - float(m.dof_armature[dof] + m.actuator_armature[a.id])  # without the rotor
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    spec.option.gravity = [0, 0, 0]
    body = spec.worldbody.add_body(name="b")
    body.add_joint(name="j", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05], mass=1e-6)
    body.inertia = [link, link, link]
    body.mass = 1.0
    body.explicitinertial = True
    if lock:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="j", solref=[0.002, 1.0])
    act = spec.add_actuator(name="m", target="j", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    for field in ("dyntype", "gaintype", "biastype"):
        setattr(act, field, getattr(mujoco, {"dyntype": "mjtDyn", "gaintype": "mjtGain", "biastype": "mjtBias"}[field])(
            int(getattr(m, f"actuator_{field}")[a.id])))
    act.dynprm, act.gainprm, act.biasprm = (m.actuator_dynprm[a.id].copy(), m.actuator_gainprm[a.id].copy(),
                                            m.actuator_biasprm[a.id].copy())
    act.forcerange, act.forcelimited = m.actuator_forcerange[a.id].copy(), mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlspec = int(m.actuator_ctrlspec[a.id])
    act.actdim = int(m.actuator_actnum[a.id])
    act.armature = float(m.actuator_armature[a.id])
    act.actearly = True  # as MuJoCo requires of a DC motor (the compiled robot's have it)
    bm = spec.compile()
    return bm, mujoco.MjData(bm)


def steady_speed(bm, bd, command: float, load: float, seconds: float = 3.0) -> tuple[float, float]:
    """(speed, torque) after ``seconds`` with the velocity setpoint ``command`` and a constant
    load torque ``load`` against the motor."""
    bd.ctrl[0] = command
    bd.qfrc_applied[0] = -load
    mujoco.mj_step(bm, bd, nstep=int(seconds / bm.opt.timestep))
    return float(bd.qvel[0]), float(bd.actuator_force[0])


# --- the idealisation first_order is the servos of models/hylos.xml, compiled exactly as before ---

# models/hylos.xml's classes: (dyntype, filter time constant, kv, speed limit, torque limit, joint armature)
FIRST_ORDER = {"alpha": (0.01, 420.0, 1.0, 25.0, 2.14), "beta": (0.01, 420.0, 1.0, 25.0, 2.14),
               "gamma": (0.01, 20.0, 3.0, 5.0, 0.097), "omega": (0.01, 10.0, 10.8, 1.7, 0.0076)}


@pytest.mark.parametrize("plant", [PlantConfig(servo="first_order"), PlantConfig(servo="model")])
def test_the_first_order_idealisation_is_the_servos_of_the_model_file(plant):
    m = build_model(None, 0.001, plant=plant)
    for n in joint_names():
        a, tau, kv, speed, torque, arm = m.actuator(n), *FIRST_ORDER[n.split("_")[1]]
        assert m.actuator_dyntype[a.id] == mujoco.mjtDyn.mjDYN_FILTEREXACT
        assert m.actuator_gaintype[a.id] == mujoco.mjtGain.mjGAIN_FIXED
        assert m.actuator_biastype[a.id] == mujoco.mjtBias.mjBIAS_AFFINE
        assert m.actuator_dynprm[a.id, 0] == tau and m.actuator_gainprm[a.id, 0] == kv
        assert m.actuator_biasprm[a.id, 2] == -kv
        assert list(m.actuator_ctrlrange[a.id]) == [-speed, speed]
        assert list(m.actuator_forcerange[a.id]) == [-torque, torque]
        assert m.actuator_armature[a.id] == 0.0 and m.dof_armature[m.joint(n).dofadr[0]] == arm


# --- the DC motor servos --------------------------------------------------------------------

@pytest.mark.parametrize("plant", [None, PlantConfig(), PlantConfig(servo="dcmotor")])
def test_every_servo_of_the_default_model_is_a_mujoco_dc_motor_with_the_datasheet_figures(plant):
    from hylos_sim.plant.model import DEFAULT_SERVO

    assert PlantConfig().servo == DEFAULT_SERVO == "dcmotor"  # one default, for a scenario and for no plant
    m = build_model(None, 0.001, plant=plant)
    for n in joint_names():
        a = m.actuator(n)
        cls = {"alpha": "hip", "beta": "knee", "gamma": "steer", "omega": "wheel"}[n.split("_")[1]]
        ds = datasheet(cls)
        assert m.actuator_dyntype[a.id] == mujoco.mjtDyn.mjDYN_DCMOTOR
        assert m.actuator_gaintype[a.id] == mujoco.mjtGain.mjGAIN_DCMOTOR
        assert m.actuator_biastype[a.id] == mujoco.mjtBias.mjBIAS_DCMOTOR
        assert m.actuator_forcerange[a.id, 1] == pytest.approx(ds["limit"])
        rotor = FIG["motor"][FIG["joint"][cls]["motor"]]["rotor_inertia"]
        assert m.actuator_armature[a.id] == pytest.approx(rotor * ds["n"] ** 2)  # the rotor, through the gear
        assert m.dof_armature[m.joint(n).dofadr[0]] == 0.0  # counted once: the joint's own cleared
        assert m.actuator_dynprm[a.id, 2] > 0  # the thermal model is on


@pytest.mark.parametrize("name, cls", [("fl_alpha", "hip"), ("fl_omega", "wheel"), ("fr_gamma", "steer")])
def test_torque_speed_points_lie_on_the_datasheet_line_until_the_current_limit(name, cls):
    ds = datasheet(cls)
    m = dc_model()
    for frac in (0.0, 0.3, 0.6, 0.9):
        bm, bd = bench(m, name)
        load = frac * ds["limit"]
        # the amplifier flat out: a setpoint far above the no-load speed, so the supply voltage decides
        bm.actuator_ctrlrange[0] = [-10 * ds["w0"], 10 * ds["w0"]]
        bm.actuator_ctrllimited[0] = 0
        speed, torque = steady_speed(bm, bd, 5 * ds["w0"], load)
        assert torque == pytest.approx(load, rel=1e-3, abs=1e-6 * ds["limit"])
        assert speed == pytest.approx(ds["w0"] * (1 - load / ds["stall"]), rel=2e-3)
    # above the current limit the torque stays at the limit, and the load drives the joint backwards
    bm, bd = bench(m, name)
    speed, torque = steady_speed(bm, bd, 0.5 * ds["w0"], 1.2 * ds["limit"], seconds=0.5)
    assert torque == pytest.approx(ds["limit"], rel=1e-6) and speed < 0


def test_a_weak_battery_lowers_the_speed_limit_on_the_torque_speed_line():
    for volts in (24.0, 18.0):
        params = robot_params(dc_model(supply_voltage=volts))
        for j, cls in enumerate(("hip", "knee", "steer", "wheel")):
            ds = datasheet(cls)
            w0 = volts / (ds["n"] * ds["km"])
            stall = ds["eta"] * ds["n"] * ds["km"] * volts / ds["r"]
            assert params.speed_limit[0, j] == pytest.approx(w0 * (1 - ds["limit"] / stall), rel=1e-9)
    assert robot_params(dc_model(supply_voltage=18.0)).speed_limit[0, 0] < 0.76 * robot_params(dc_model()).speed_limit[0, 0]


@pytest.mark.parametrize("joint", ["fl_alpha", "fl_beta"])
def test_velocity_step_of_a_hip_and_a_knee_on_the_standing_robot(joint):
    """The standing robot on the floor, one leg joint stepped: a small step follows the velocity
    loop (first order, time constant 1 / omega_c of docs/plant.md, lengthened by the load the leg
    carries); a large one is held at the current limit while the rotor accelerates."""
    m = dc_model()
    loop = FIG["loop"]
    tau_loop = (loop["delay_samples"] / loop["sample_rate"]) / math.radians(90 - loop["phase_margin_deg"])
    a = m.actuator(joint).id
    dof = m.joint(joint).dofadr[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_step(m, d, nstep=1500)  # settle on the floor
    start = float(d.qvel[dof])
    for step, expect in ((0.01, "loop"), (0.5, "limit")):
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        mujoco.mj_step(m, d, nstep=1500)
        d.ctrl[a] = step
        speeds, forces = [], []
        for _ in range(400):
            mujoco.mj_step(m, d)
            speeds.append(d.qvel[dof] - start)
            forces.append(d.actuator_force[a])
        speeds, forces = np.array(speeds), np.abs(forces)
        t63 = (np.argmax(speeds >= 0.632 * step) + 1) * m.opt.timestep
        # reaches the setpoint, less the proportional loop's error under the leg's load (load / kd)
        assert abs(speeds[-50:].mean() - step) < 0.1 * step
        if expect == "loop":
            assert tau_loop * 0.8 <= t63 <= tau_loop * 3.0, t63
            assert forces.max() < 0.9 * m.actuator_forcerange[a, 1]
        else:
            limit = m.actuator_forcerange[a, 1]
            rotor = m.actuator_armature[a]
            assert forces[:10].min() >= 0.99 * limit  # held at the current limit
            # no faster than the limit can accelerate the rotor alone
            assert t63 >= 0.632 * step * rotor / limit
            assert t63 <= 3.0 * 0.632 * step * rotor / limit + 5 * tau_loop


def test_a_held_stall_torque_heats_the_winding_with_the_datasheet_time_constant():
    ds = datasheet("knee")
    m = dc_model()
    bm, bd = bench(m, "fl_beta", lock=True)
    hold = 0.8 * ds["limit"]
    kd = bm.actuator_gainprm[0, 6]
    bd.ctrl[0] = hold / kd  # the loop asks for this torque against the locked joint
    i_motor = hold / (ds["eta"] * ds["n"] * ds["km"])
    rise = i_motor ** 2 * ds["r"] * ds["rth"]  # the winding's steady rise over its housing
    temp_slot = 0
    mujoco.mj_step(bm, bd, nstep=int(ds["tau_th"] / bm.opt.timestep))
    assert bd.actuator_force[0] == pytest.approx(hold, rel=1e-6)
    assert bd.act[temp_slot] == pytest.approx(rise * (1 - math.exp(-1)), rel=0.01)
    mujoco.mj_step(bm, bd, nstep=int(4 * ds["tau_th"] / bm.opt.timestep))
    assert bd.act[temp_slot] == pytest.approx(rise * (1 - math.exp(-5)), rel=0.01)
    # the metrics' winding temperature integrates the same model from the delivered current
    ids_model = build_model(None, 0.001, plant=PlantConfig(servo="dcmotor"))
    n = int(5 * ds["tau_th"] / 0.01)
    current = np.zeros((n, 16))
    current[:, joint_names().index("fl_beta")] = hold / (ds["n"] * ds["km"])  # at the output: force / K
    temp = winding_temperature(ids_model, current, 0.01)
    ambient = FIG["supply"]["ambient"]
    assert temp[-1, 1] - ambient == pytest.approx(bd.act[temp_slot], rel=0.01)


def test_mujoco_heats_the_winding_by_the_commanded_current_while_forcerange_clamps():
    """MuJoCo 4.1's thermal state takes its current from the controller's voltage, (V - K omega) / R,
    not from the torque that ``forcerange`` (the ``saturation`` current limit) lets through: a
    stalled motor asked for more than its limit heats as if the whole current flowed. Why the
    metrics integrate the winding from the delivered current, and copper's tempcoef is not applied
    (docs/plant.md). Should MuJoCo change this, this test says so."""
    ds = datasheet("knee")
    bm, bd = bench(dc_model(), "fl_beta", lock=True)
    bd.ctrl[0] = 1.0  # kd x 1 rad/s: far above the limit; the drive voltage clamps at the supply
    mujoco.mj_step(bm, bd, nstep=100)
    assert bd.actuator_force[0] == pytest.approx(ds["limit"])
    r_out, cap = bm.actuator_gainprm[0, 0], bm.actuator_dynprm[0, 3]
    commanded = V / r_out  # at stall, the controller's voltage clamped at the supply
    delivered = ds["limit"] / (ds["n"] * ds["km"])
    rate = bd.act_dot[0]
    assert rate == pytest.approx((r_out * commanded ** 2 - bd.act[0] / bm.actuator_dynprm[0, 2]) / cap, rel=1e-3)
    assert rate > 100 * r_out * delivered ** 2 / cap


def test_electrical_energy_exceeds_mechanical_by_the_copper_and_gear_losses():
    ds = datasheet("hip")
    m = dc_model()
    bm, bd = bench(m, "fl_alpha")
    load = 0.5 * ds["limit"]
    bd.ctrl[0] = 0.5 * ds["w0"]
    bd.qfrc_applied[0] = -load
    force, speed = [], []
    for _ in range(2000):
        mujoco.mj_step(bm, bd)
        force.append(bd.actuator_force[0])
        speed.append(bd.qvel[0])
    force, speed = np.array(force), np.array(speed)
    full_f, full_w = np.zeros((len(force), 16)), np.zeros((len(force), 16))
    col = joint_names().index("fl_alpha")
    full_f[:, col], full_w[:, col] = force, speed
    temp = np.full_like(full_f, FIG["supply"]["ambient"])
    e_el = electrical_power(m, full_f, full_w, temp)[:, col].sum() * bm.opt.timestep
    e_mech = float(np.sum(force * speed) * bm.opt.timestep)
    i_motor = force / (ds["eta"] * ds["n"] * ds["km"])
    copper = float(np.sum(i_motor ** 2 * ds["r"]) * bm.opt.timestep)
    gear = e_mech * (1 - ds["eta"]) / ds["eta"]
    assert e_mech > 0 and e_el > e_mech
    assert e_el - e_mech == pytest.approx(copper + gear, rel=1e-9)


# --- the plant keys, the currents, the metrics -----------------------------------------------

SEEN: dict = {}


class Spy:
    """Holds every joint still and keeps the first measurement's currents."""

    def step(self, measurement):
        SEEN.setdefault("currents", measurement.currents)
        return np.zeros((4, 4))


@pytest.mark.parametrize("key", ["supply_voltage", "ambient_temperature"])
def test_dc_motor_keys_under_other_servos_are_one_line_errors(key):
    with pytest.raises(ConfigError, match=f"{key}: applies to servo = 'dcmotor' only"):
        PlantConfig(servo="first_order", **{key: 20.0})


def test_a_supply_too_weak_to_hold_the_current_limit_is_a_one_line_error():
    ds = datasheet("steer")  # the highest copper drop at its limit: R_motor I_max
    need = ds["r"] * ds["i_max"]
    with pytest.raises(ConfigError, match="supply_voltage: .* cannot hold a steer servo"):
        PlantConfig(servo="dcmotor", supply_voltage=0.9 * need)
    PlantConfig(servo="dcmotor", supply_voltage=1.1 * need)


def test_the_run_gives_currents_and_dc_metrics_under_dcmotor_and_nan_otherwise():
    from hylos_sim import Simulation, load_scenario
    from hylos_sim.data import SCENARIO_DIR
    from hylos_sim.sim.metrics import DC_METRICS

    seen = SEEN
    over = {"run.duration": 3.0, "bounds.settle_time": 0.5}
    for servo in ("dcmotor", "first_order"):
        seen.clear()
        sim = Simulation(load_scenario(SCENARIO_DIR / "flat_line.toml", {**over, "plant.servo": servo}), controller=Spy())
        r = sim.run()
        if servo == "dcmotor":
            assert seen["currents"].shape == (4, 4)
            assert all(np.isfinite(r.metrics[k]) for k in DC_METRICS)
            hip_current = r.metrics["hip_current_rms_a"]
            assert r.metrics["winding_temp_max_c"] > FIG["supply"]["ambient"]
        else:
            assert seen["currents"] is None
            assert all(math.isnan(r.metrics[k]) for k in DC_METRICS)
            # the same robot held up by today's servos: their hip torques, as motor currents, are the DC motors'
            ds = datasheet("hip")
            after = r.truth.time[: r.truth.n] >= 0.5
            hips = [i for i, n in enumerate(joint_names()) if n.endswith("_alpha")]
            torque_rms = np.sqrt(np.mean(r.truth.act_force[: r.truth.n][after][:, hips] ** 2))
            assert hip_current == pytest.approx(torque_rms / (ds["eta"] * ds["n"] * ds["km"]), rel=0.2)


class TorqueSpy:
    """Holds every joint still and keeps every measurement's currents and torques."""

    def __init__(self):
        self.seen = []

    def step(self, measurement):
        self.seen.append((measurement.currents.copy(), measurement.efforts.copy()))
        return np.zeros((4, 4))


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_the_dc_motors_torques_are_derived_from_the_measured_currents(noise):
    """On the DC motors, ``efforts`` is what the current sensor gives turned into torque, eta K i:
    the currents' noise through eta K, not a second, independent noise."""
    from hylos_sim import Simulation, load_scenario
    from hylos_sim.data import SCENARIO_DIR

    over = {"run.duration": 1.0, "bounds.settle_time": 0.2, "sensors.currents.noise": noise, "sensors.efforts.noise": 3.0}
    spy = TorqueSpy()
    sim = Simulation(load_scenario(SCENARIO_DIR / "flat_line.toml", over), controller=spy)
    sim.run()
    classes = {"alpha": "hip", "beta": "knee", "gamma": "steer", "omega": "wheel"}
    eta_k = np.array([(lambda ds: ds["eta"] * ds["n"] * ds["km"])(datasheet(classes[n.split("_")[1]]))
                      for n in joint_names()]).reshape(4, 4)  # N m at the output per motor ampere
    scale = 1.0 / eta_k
    for currents, efforts in spy.seen:
        np.testing.assert_allclose(efforts, currents / scale, rtol=1e-12, atol=1e-12)
    quiet = TorqueSpy()  # sensors.efforts.noise is not applied on top: the same torques without it
    Simulation(load_scenario(SCENARIO_DIR / "flat_line.toml", {**over, "sensors.efforts.noise": 0.0}),
               controller=quiet).run()
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(spy.seen, quiet.seen)) and len(spy.seen) == len(quiet.seen)


def test_the_recording_shows_the_motor_currents_and_windings_the_metrics_read(tmp_path):
    """Under dcmotor the recording logs each group's motor currents against the amplifier's limit
    and the hottest winding of each group; recorded at every sample, their peaks are the metrics'
    (the winding integrated across the recording's pieces, as the metric integrates the run)."""
    from hylos_sim import load_scenario
    from hylos_sim.data import SCENARIO_DIR
    from hylos_sim.record.readback import RecordingReader
    from hylos_sim.run import run_scenario

    over = {"run.duration": 4.0, "bounds.settle_time": 0.5, "plant.servo": "dcmotor", "recording.scene": False}
    out = run_scenario(load_scenario(SCENARIO_DIR / "flat_line.toml", over), rrd=tmp_path / "dc.rrd")
    m = out.result.metrics
    with RecordingReader(tmp_path / "dc.rrd") as rec:
        t, hot = rec.series("/motors/winding_temp")
        assert hot.shape == (out.result.truth.n, 4)
        assert hot.max() == m["winding_temp_max_c"]  # the same model, the same samples, bit for bit
        for group in ("hip", "knee", "steer", "wheel"):
            tc, amps = rec.series(f"/motors/{group}/current")
            late = np.abs(amps[tc >= 500_000_000])
            assert late.max() == pytest.approx(m[f"{group}_current_max_a"], rel=1e-12)
            _, limit = rec.series(f"/motors/{group}/limit_max")
            assert np.all(np.abs(amps) <= limit[0] * (1 + 1e-9))  # within the amplifier's limit
    # the other servos have no motors to show
    run_scenario(load_scenario(SCENARIO_DIR / "flat_line.toml", {**over, "plant.servo": "first_order"}), rrd=tmp_path / "fo.rrd")
    with RecordingReader(tmp_path / "fo.rrd") as rec:
        with pytest.raises(Exception, match="no series /motors/winding_temp"):
            rec.series("/motors/winding_temp")

"""The DC motor servos' heat and power (``plant.servo = "dcmotor"``, docs/plant.md "Servos as DC
motors"), beside the servos' figures (:class:`hylos_sim.plant.model.DcServo`): the windings'
temperatures from the delivered currents, the motors' currents, their current limits and the
electrical power each takes from its supply. The metrics (:mod:`hylos_sim.sim.metrics`) and the recording
(:mod:`hylos_sim.record.telemetry`) both read them from here.
"""

from __future__ import annotations

import numpy as np

from .model import dc_servos_of, joint_names


class WindingHeat:
    """The DC motors' winding temperatures, integrated sample by sample across calls (a recording
    logs a run in pieces): :meth:`step` takes the currents of the next samples and returns their
    temperatures. The model of :func:`winding_temperature`."""

    def __init__(self, model, dt: float):
        ids = [model.actuator(n).id for n in joint_names()]
        dyn, gain = model.actuator_dynprm[ids], model.actuator_gainprm[ids]
        self.rth, cap, self.ta = dyn[:, 2], dyn[:, 3], dyn[:, 4]
        self.r0, self.alpha, self.tref = gain[:, 0], gain[:, 2], gain[:, 3]
        self.decay = np.exp(-dt / (self.rth * cap))
        self.rise = np.zeros(len(ids))  # K above ambient, before the next sample

    def step(self, current: np.ndarray) -> np.ndarray:
        """Temperatures (degC), (n, 16), at the samples of ``current`` (A at the gear output)."""
        out = np.empty_like(current)
        rise, decay, rth, r0, alpha, ta, tref = self.rise, self.decay, self.rth, self.r0, self.alpha, self.ta, self.tref
        for k in range(len(current)):
            out[k] = rise
            power = r0 * (1.0 + alpha * (rise + ta - tref)) * current[k] ** 2
            rise = rise * decay + power * rth * (1.0 - decay)
        self.rise = rise
        return out + ta


def winding_temperature(model, current: np.ndarray, dt: float) -> np.ndarray:
    """Winding temperatures (degC), (n, 16), of the DC motors of ``model`` driven by ``current``
    (A at the gear output, force / K: the current the amplifier delivers), sampled every ``dt``:
    MuJoCo's thermal model (dT/dt = (R(T) i^2 - T / R_th) / C, T above ambient, R(T) = R (1 +
    alpha (T + T_a - T_ref))) with its figures read from the compiled model, integrated exactly over
    each sample with the power held. MuJoCo's own state heats by the current the controller
    commands, which exceeds the delivered one while ``forcerange`` clamps the torque
    (docs/plant.md, "MuJoCo's DC motor, as found"); this follows the delivered one."""
    return WindingHeat(model, dt).step(current)


def dc_constants(model) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The DC motor servos' actuator ids, output-side motor constants K and gear efficiencies, in
    actuator order (:func:`hylos_sim.plant.model.joint_names`)."""
    servos = dc_servos_of(model)
    ids = [model.actuator(n).id for n in joint_names()]
    return ids, np.array([s.K for s in servos]), np.array([s.efficiency for s in servos])


def motor_currents(model, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A at the gear output, A in the motor), (n, 16), of the output torques ``force`` (N m):
    force / K, the current the amplifier delivers as the output sees it, and that over the gear's
    efficiency, the motor's own (torque / (eta K))."""
    _, K, eta = dc_constants(model)
    i_out = force / K
    return i_out, i_out / eta


def current_limits(model) -> np.ndarray:
    """The output torque (N m), (16,), at which each servo's amplifier limits its current: its
    ``forcerange``."""
    ids = [model.actuator(n).id for n in joint_names()]
    return np.abs(model.actuator_forcerange[ids]).max(axis=1)


def electrical_power(model, force: np.ndarray, speed: np.ndarray, temp: np.ndarray) -> np.ndarray:
    """W each DC motor takes from its supply, (n, 16): V i with the motor's current i = force /
    (eta K) and its terminal voltage V = i R(T) + kM omega_motor, written at the gear output as
    V = (force / K) (R / eta)(T) + K omega (:class:`hylos_sim.plant.model.DcServo`)."""
    ids, K, eta = dc_constants(model)
    gain = model.actuator_gainprm[ids]
    r_out = gain[:, 0] * (1.0 + gain[:, 2] * (temp - gain[:, 3]))  # temp in degC
    volts = force / K * r_out + K * speed
    return volts * force / (eta * K)

"""Deliberately broken controllers: a gate is proven by a broken implementation that fails it.

Each is a controller of the port (:mod:`.ports`) that gets one part of the job wrong, so that a
scenario's gates can be shown to fail it (``tests/test_broken_controllers.py`` runs all four on every shipped
scenario, through ``run --check`` and through ``hylos-sim check``). Use them the same way for your
own scenarios: a gate that one of these passes does not say that the robot did its job.

- :class:`Zeros`: every target 0; the robot stands where it starts.
- :class:`NoDrive`: the paper's posture loop with its reference held at the start pose: the
  platform is levelled, the robot never drives.
- :class:`LegsStill`: the wheels spin at the reference's speed, steering and legs held: the robot
  drives straight ahead at the nominal speed and the platform follows the ground.
- :class:`RandomTargets`: seeded random joint speeds within the servos' limits (option ``seed``).
- :class:`SomeSeeds`: the paper's controller, standing still on about one seed in ten (not in
  :data:`BROKEN`: it passes most seeds; the seed rule of ``hylos-sim falsify`` is proven with it).

Choose one with ``--set controller.class=hylos_sim.control.broken:Zeros``.

And a controller only mildly worse than the paper's, which the gates over seeds (``hylos-sim
check``) must tell from it although each of its runs may keep every per-run bound
(``tests/test_gates_fail.py``):

- :class:`NoisyTargets`: the paper's controller with seeded Gaussian noise of ``options.noise``
  rad/s (default 0.03) on its hip, knee and steering speeds (``options.seed``). On flat_line's
  first 6 s over run.seed 0-19 its max roll error is 0.34-0.42 deg, the paper's 0.05-0.19 (mujoco
  4.1.0), both within flat_line's per-run bound of 1 deg.
"""

from __future__ import annotations

import numpy as np

from .paper import PaperController
from .ports import ControllerContext, Measurement


class Zeros:
    """Every actuator target 0 (rad/s): the robot stands still."""

    def __init__(self, context: ControllerContext):
        self.context = context

    def step(self, m: Measurement) -> np.ndarray:
        return np.zeros((4, 4))


class _HeldReference:
    """A reference path held at its start pose: ``sample(t)`` is the start pose, at rest."""

    def __init__(self, path):
        self.pose = np.asarray(path.sample(0.0)[0], float).copy()

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.pose.copy(), np.zeros(3)


class NoDrive:
    """The paper's controller (its default keys) with the reference held at the start: posture
    control on (eq. 19-20), trajectory feedback (eq. 21-23) holding the start pose."""

    def __init__(self, context: ControllerContext):
        held = ControllerContext(context.params, _HeldReference(context.path), context.dt, {})
        self.inner = PaperController(held)

    def step(self, m: Measurement):
        return self.inner.step(m).targets


class LegsStill:
    """Hip, knee and steering speeds 0; every wheel at the reference's current speed over the
    wheel radius (omega = |u_d_dot| / rw): straight ahead at the nominal speed, the legs still."""

    def __init__(self, context: ControllerContext):
        self.path = context.path
        self.rw = np.asarray(context.params.rw, float)

    def step(self, m: Measurement) -> np.ndarray:
        _, rate = self.path.sample(m.time)
        targets = np.zeros((4, 4))
        targets[:, 3] = float(np.hypot(rate[0], rate[1])) / self.rw
        return targets


class RandomTargets:
    """Seeded uniform random joint speeds within each servo's speed limit (``options.seed``)."""

    def __init__(self, context: ControllerContext):
        self.limit = np.asarray(context.params.speed_limit, float)
        self.rng = np.random.default_rng(int(context.options.get("seed", 0)))

    def step(self, m: Measurement) -> np.ndarray:
        return self.rng.uniform(-self.limit, self.limit)


class NoisyTargets:
    """The paper's controller (its default keys) with seeded Gaussian noise (``options.noise`` rad/s,
    ``options.seed``) on the hip, knee and steering speeds, within the servos' limits."""

    def __init__(self, context: ControllerContext):
        self.inner = PaperController(ControllerContext(context.params, context.path, context.dt, {}))
        self.noise = float(context.options.get("noise", 0.03))
        if not 0.0 <= self.noise <= 1.0:
            raise ValueError(f"NoisyTargets: options.noise must be between 0 and 1 rad/s (got {self.noise!r})")
        self.limit = np.asarray(context.params.speed_limit, float)
        self.rng = np.random.default_rng(int(context.options.get("seed", 0)))

    def step(self, m: Measurement) -> np.ndarray:
        targets = np.array(self.inner.step(m).targets, float)
        targets[:, :3] += self.rng.normal(0.0, self.noise, (4, 3))
        return np.clip(targets, -self.limit, self.limit)


BROKEN = {"zeros": Zeros, "no_drive": NoDrive, "legs_still": LegsStill, "random": RandomTargets}
"""The broken controllers by short name (the gates' tests and ``hylos-sim check --help`` list them)."""

WORSE = {"noisy": NoisyTargets}
"""The mildly worse controllers by short name: each run may keep its bounds; the gates over seeds must not."""

class SomeSeeds:
    """The paper's controller (its default keys), or :class:`Zeros` on a share of the seeds: at its
    first tick it hashes the inclinometer's reading (its noise is drawn from ``run.seed``) with
    ``options.salt`` into a number u in [0, 1) and stands still from then on when u < ``options.share``
    (default 0.1: about one seed in ten). A controller that fails by the draw, for the seed rule of
    ``hylos-sim falsify`` (tests/test_falsify.py): it sees only its measurements, as every controller."""

    def __init__(self, context: ControllerContext):
        self.share = float(context.options.get("share", 0.1))
        self.salt = str(context.options.get("salt", "")).encode()
        self.inner = PaperController(ControllerContext(context.params, context.path, context.dt, {}))
        self.broken: bool | None = None

    @staticmethod
    def draw(m: Measurement, salt: bytes = b"") -> float:
        import hashlib
        import struct

        digest = hashlib.sha256(struct.pack("<dd", float(m.phi), float(m.psi)) + salt).digest()
        return int.from_bytes(digest[:8], "little") / 2.0 ** 64

    def step(self, m: Measurement):
        if self.broken is None:
            self.broken = self.draw(m, self.salt) < self.share
        return np.zeros((4, 4)) if self.broken else self.inner.step(m).targets

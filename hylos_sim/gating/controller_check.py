"""``hylos-sim check-controller module:Class``: a controller checked against the port before it runs,
in the spirit of Gymnasium's ``check_env``.

The controller is built with the context a scenario gives it (its robot parameters, reference path,
control period and ``[controller.options]``), then fed two sequences of measurements: synthetic
ones (seeded draws around the start: tilts, leg angles, positions, and the optional sensors the
scenario enables) and recorded ones (what the sensors read during a short run of the scenario with
its own controller). Each sequence goes to a fresh instance, and again to a second fresh instance
for determinism. The checks, one line each: it builds, it steps without raising, its output is
(4, 4) targets (an array or a :class:`.ControlOutput`), they are finite, two fresh instances given
the same inputs return the same outputs, it leaves its inputs (the measurements and the context)
as they were, and its step time (median and worst) is within the control period.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control.loading import build_controller, load_controller_class
from ..control.ports import ControllerOutputError, Measurement, as_output
from ..errors import ConfigError, SimulationError
from ..scenario import Scenario

RECORDED_S = 3.0  # s of the scenario run to record measurements from
N_SYNTHETIC = 40  # synthetic measurements


@dataclass
class Check:
    name: str
    passed: bool
    detail: str

    def __str__(self) -> str:
        return f"  {'PASS' if self.passed else 'FAIL'}  {self.name}: {self.detail}"


@dataclass
class _Feed:
    """One instance fed one sequence: its outputs, step times, and the first problem."""

    outputs: list
    times: list
    error: str | None = None  # it raised
    shape: str | None = None  # an output that is not (4, 4) targets
    mutated: str | None = None  # an input it changed


def synthetic_measurements(sc: Scenario, params, path, dt: float, n: int = N_SYNTHETIC, seed: int = 0) -> list[Measurement]:
    """Seeded measurements a robot near the start could read: tilts up to 15 deg, leg angles within
    0.3 rad of home, steering within 0.5 rad, a position within 0.2 m of the reference, and the
    force, IMU and effort readings (the ones the scenario enables)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = k * dt
        (x_d, y_d, theta_d), _ = path.sample(t)
        small = k == 0  # the first: at rest, level, at home
        tilt = np.zeros(2) if small else rng.uniform(-0.26, 0.26, 2)
        out.append(Measurement(
            time=t, phi=float(tilt[0]), psi=float(tilt[1]),
            alpha=params.home[:, 0] + (0 if small else rng.uniform(-0.3, 0.3, 4)),
            beta=params.home[:, 1] + (0 if small else rng.uniform(-0.3, 0.3, 4)),
            gamma=np.zeros(4) if small else rng.uniform(-0.5, 0.5, 4),
            x=float(x_d + (0 if small else rng.uniform(-0.2, 0.2))), y=float(y_d + (0 if small else rng.uniform(-0.2, 0.2))),
            theta=float(theta_d + (0 if small else rng.uniform(-0.3, 0.3))),
            forces=np.column_stack([rng.normal(0, 5, (4, 2)), rng.uniform(20, 60, 4)]) if sc.sensors.force.enabled else None,
            gyro=rng.normal(0, 0.05, 3) if sc.sensors.imu.enabled else None,
            accel=np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.3, 3) if sc.sensors.imu.enabled else None,
            efforts=rng.normal(0, 1.0, (4, 4))))
    return out


class _Recorder:
    """Wraps the scenario's controller in a run, keeping a copy of every measurement it is given."""

    def __init__(self, inner):
        self.inner, self.seen = inner, []

    def step(self, m):
        self.seen.append(copy.deepcopy(m))
        return self.inner.step(m)


class _Still:
    """Stands in while the simulation is built, so that its controller is built apart (below)."""

    def step(self, m):
        return np.zeros((4, 4))


def recorded_measurements(sc: Scenario, seconds: float = RECORDED_S):
    """(measurements, the simulation): what the sensors read in the first ``seconds`` of the
    scenario run with its own controller (fewer if that run stops; none if it cannot be built,
    which is the check's to report when it is the controller checked)."""
    from ..sim.simulation import Simulation

    sim = Simulation(sc, controller=_Still())
    context = {"params": sim.params, "path": sim.path, "dt": 1.0 / sc.run.control_rate}
    try:
        own = build_controller(sc.controller, context, sc.source, sc.controller_search_dir)
    except ConfigError:
        return [], sim
    rec = sim.controller = _Recorder(own)
    try:
        for _ in range(min(sim.n_ticks, int(round(seconds * sc.run.control_rate)))):
            sim.step_control()
    except SimulationError:
        pass
    return rec.seen, sim


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True)
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (a != a and b != b)
    return a == b


def _changed(before, after) -> str | None:
    """The first field of a dataclass (a measurement, the robot's parameters) that differs."""
    for f in dataclasses.fields(before):
        if f.compare and not _same(getattr(before, f.name), getattr(after, f.name)):
            return f.name
    return None


def _feed(ctl, inputs: list[Measurement], clock: Callable[[], float]) -> _Feed:
    feed = _Feed([], [])
    for i, pristine in enumerate(inputs):
        m = copy.deepcopy(pristine)
        t0 = clock()
        try:
            result = ctl.step(m)
        except Exception as exc:  # the check's finding, not the check's failure
            feed.error = f"{type(exc).__name__}: {exc} (measurement {i})"
            break
        feed.times.append(clock() - t0)
        if feed.mutated is None and (field := _changed(pristine, m)) is not None:
            feed.mutated = f"measurement.{field} (measurement {i})"
        try:
            out = as_output(result)
        except (ControllerOutputError, TypeError, ValueError) as exc:
            feed.shape = feed.shape or f"{exc} (measurement {i})"
            feed.outputs.append(None)
            continue
        feed.outputs.append((out.targets.copy(), {k: copy.deepcopy(v) for k, v in dict(out.diagnostics).items()}))
    return feed


def _same_value(a, b) -> bool:
    try:
        return _same(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    except (TypeError, ValueError):  # a diagnostic that is not numbers
        return a == b


def _equal_outputs(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return _same(a[0], b[0]) and set(a[1]) == set(b[1]) and all(_same_value(a[1][k], b[1][k]) for k in a[1])


def _ms(s: float) -> str:
    ms = 1e3 * s
    return f"{ms:.3g} ms"


def check_controller(name: str, sc: Scenario, *, clock: Callable[[], float] = time.perf_counter,
                     seconds: float = RECORDED_S, n_synthetic: int = N_SYNTHETIC) -> tuple[str, list[Check]]:
    """(a heading line, the checks) for the controller class ``name`` (``package.module:Class``)
    built with scenario ``sc``'s context. A class that cannot be imported is a :class:`ConfigError`."""
    cls = load_controller_class(name, "check-controller", sc.controller_search_dir, key=name)
    recorded, sim = recorded_measurements(sc, seconds)
    dt = 1.0 / sc.run.control_rate
    context = {"params": sim.params, "path": sim.path, "dt": dt}
    cfg = dataclasses.replace(sc.controller, cls=name, options={} if sc.controller.is_paper else sc.controller.options)
    sequences = {"synthetic": synthetic_measurements(sc, sim.params, sim.path, dt, n_synthetic, sc.run.seed),
                 "recorded": recorded}
    heading = (f"hylos-sim check-controller {name} on {sc.name} (control period {_ms(dt)}; "
               f"{len(sequences['synthetic'])} synthetic and {len(recorded)} recorded measurements)")
    checks: list[Check] = []
    params_before = copy.deepcopy(sim.params)
    feeds: dict[str, list[_Feed]] = {}
    try:
        for label, inputs in sequences.items():  # a fresh instance a sequence, and a second one for determinism
            feeds[label] = [_feed(build_controller(cfg, context, sc.source, cls=cls), inputs, clock) for _ in range(2)]
    except ConfigError as exc:
        checks.append(Check("builds", False, exc.message))
        return heading, checks
    checks.append(Check("builds", True, f"{cls.__name__}(context), 4 instances, with the scenario's options"))
    first = [(label, f[0]) for label, f in feeds.items()]
    raised = [(label, f.error) for label, f in first if f.error]
    checks.append(Check("steps", not raised, "; ".join(f"{label}: raised {e}" for label, e in raised)
                        or "every measurement stepped without raising"))
    bad = [(label, f.shape) for label, f in first if f.shape]
    outs = [o for _, f in first for o in f.outputs if o is not None]
    checks.append(Check("output", not bad and bool(outs), "; ".join(f"{label}: {s}" for label, s in bad)
                        or ("(4, 4) targets from every step" if outs else "no output to check")))
    nonfinite = [(label, i) for label, f in first for i, o in enumerate(f.outputs) if o is not None and not np.isfinite(o[0]).all()]
    checks.append(Check("finite", not nonfinite and bool(outs),
                        f"non-finite targets from {len(nonfinite)} step(s), first: {nonfinite[0][0]} measurement {nonfinite[0][1]}"
                        if nonfinite else "every target is finite" if outs else "no output to check"))
    differ = [(label, next(i for i, (a, b) in enumerate(zip(f[0].outputs, f[1].outputs)) if not _equal_outputs(a, b)))
              for label, f in feeds.items()
              if len(f[0].outputs) != len(f[1].outputs) or any(not _equal_outputs(a, b) for a, b in zip(f[0].outputs, f[1].outputs))]
    checks.append(Check("deterministic", not differ and bool(outs),
                        "; ".join(f"two fresh instances differ on {label} measurement {i}" for label, i in differ)
                        or ("two fresh instances given the same inputs returned the same outputs" if outs else "no output to check")))
    mutated = [(label, f.mutated) for label, f in first if f.mutated]
    field = _changed(params_before, sim.params)
    if field is not None:
        mutated.append(("context", f"context.params.{field}"))
    checks.append(Check("inputs untouched", not mutated, "; ".join(f"{label}: changed {m}" for label, m in mutated)
                        or "no measurement and no context.params array was changed"))
    times = np.array([t for f in feeds.values() for feed in f for t in feed.times])
    if times.size:
        median, worst = float(np.median(times)), float(times.max())
        checks.append(Check("step time", worst <= dt, f"median {_ms(median)}, worst {_ms(worst)} "
                            f"({100 * worst / dt:.3g} % of the {_ms(dt)} control period)"))
    else:
        checks.append(Check("step time", False, "no step finished"))
    return heading, checks


def report(heading: str, checks: list[Check]) -> tuple[str, int]:
    """The printed report and the exit code (0 all passed, 1 a check failed)."""
    failed = [c.name for c in checks if not c.passed]
    tail = f"{len(failed)} of {len(checks)} checks failed: {', '.join(failed)}" if failed else f"all {len(checks)} checks passed"
    return "\n".join([heading, *map(str, checks), tail]), 1 if failed else 0

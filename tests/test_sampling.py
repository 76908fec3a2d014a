"""The sample clock: MuJoCo's sensor stage runs only on the steps whose sensors are read, and the
run is bit for bit the run that computes every sensor at every step."""

import numpy as np
import pytest

from hylos_sim import Simulation
from hylos_sim.plant.sampling import tick_segments
from hylos_sim.scenario import SCENARIO_DIR


@pytest.mark.parametrize("steps, latency, sample", [(100, 0, 10), (100, 25, 10), (100, 99, 10), (100, 100, 10),
                                                    (7, 3, 7), (1, 0, 1), (60, 10, 20)])
def test_segments_cover_the_tick_with_sensors_on_where_read(steps, latency, sample):
    segments = tick_segments(steps, latency, sample)
    assert sum(n for n, _, _ in segments) == steps
    on, start, writes = set(), 0, []
    for n, sensors, write in segments:
        if write:
            writes.append(start)
        if sensors:
            on |= set(range(start, start + n))
        start += n
    assert on == set(range(0, steps, sample)) | {steps - 1}  # every sample step and the last, no other
    assert writes == [latency]


@pytest.mark.parametrize("args", [(0, 0, 10), (100, -1, 10), (100, 101, 10), (100, 0, 0)])
def test_segments_refuse_impossible_ticks(args):
    with pytest.raises(ValueError):
        tick_segments(*args)


def _run(every_step: bool) -> Simulation:
    sim = Simulation.from_file(SCENARIO_DIR / "paper_slopes.toml", {"run.duration": 3.0, "run.latency": 0.025})
    if every_step:  # the sensors computed at every step: one segment each side of the latency
        before, after = sim._steps
        sim.segments = ((before, True, False), (after, True, True))
    read, sim.read = sim.sensors.read, []
    sim.sensors.read = lambda d, idx: sim.read.append(read(d, idx)) or sim.read[-1]
    sim.run()
    return sim


def test_sensors_at_their_samples_only_change_nothing():
    lean, full = _run(False), _run(True)
    assert lean.tick == full.tick == 30
    for name in ("time", "qpos", "qvel", "xmat", "act_force", "contact"):
        a, b = getattr(lean.truth, name), getattr(full.truth, name)
        assert np.array_equal(a[: lean.truth.n], b[: full.truth.n]), name
    assert np.array_equal(lean.ticks.array("targets"), full.ticks.array("targets"))
    # the robot's own sensors (encoders, wheel forces) as the controller read them
    assert len(lean.read) == len(full.read) == 30
    for ma, mb in zip(lean.read, full.read):
        for name in ("alpha", "beta", "gamma", "forces", "phi", "psi"):
            assert np.array_equal(getattr(ma, name), getattr(mb, name)), name


def test_read_tick_gathers_the_samples_and_their_orientation_at_once():
    """read_tick's times and values are read's; its R is orientation(values), its memory sample after
    sample for each entry (the layout the inclinometer's buffers are made from)."""
    from hylos_sim import Simulation
    from hylos_sim.scenario import SCENARIO_DIR

    sim = Simulation.from_file(SCENARIO_DIR / "flat_line.toml", {"run.duration": 1.0})
    for _ in range(3):
        sim.step_control()
    probes = sim._probes
    times, values, R = probes.read_tick(sim.data)
    t2, v2 = probes.read(sim.data)
    assert np.array_equal(times, t2) and np.array_equal(values, v2)
    assert times[0] == pytest.approx(0.2) and np.all(np.diff(times) > 0)  # the last tick's, [0.2, 0.3)
    assert np.array_equal(R, probes.orientation(values))
    assert R.strides[0] == R.itemsize and R.strides[2] < R.strides[1]
    i, j = probes.columns["platform_xaxis"], probes.columns["platform_zaxis"]
    assert np.array_equal(R[:, :, 0], values[:, i]) and np.array_equal(R[:, :, 2], values[:, j])

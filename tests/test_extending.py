"""docs/extending.md's three examples, run as written there: a terrain kind, a metric and a sensor,
each one definition, reach everything their registry feeds (scenario keys, validation, the run,
the metrics table, list --metrics, the bounds, the controller's measurement)."""

import re
from pathlib import Path

import numpy as np
import pytest

from hylos_sim import Simulation, load_scenario
from hylos_sim.errors import ConfigError
from hylos_sim.scenario import SCENARIO_DIR

DOC = Path(__file__).resolve().parent.parent / "docs" / "extending.md"
FLAT = SCENARIO_DIR / "flat_line.toml"
API_SECTION = "\n## A sweep and a check from Python"  # its example is tests/test_campaign.py's


def example(n: int) -> dict:
    """Run the n-th ``python`` block of docs/extending.md; its names."""
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text().split(API_SECTION)[0], re.S)
    assert len(blocks) == 3
    ns: dict = {"__name__": f"extending_example_{n}"}
    exec(compile(blocks[n], f"{DOC}:block{n}", "exec"), ns)
    return ns


@pytest.fixture
def terrain_kind():
    from hylos_sim.world import terrain_kinds as tk

    ns = example(0)
    yield ns
    del tk.KINDS["washboard"]


@pytest.fixture
def metric():
    from hylos_sim.sim import metrics

    ns = example(1)
    yield ns
    del metrics.METRICS["height_error_max_m"]


@pytest.fixture
def sensor():
    from hylos_sim.plant import sensors
    from hylos_sim.plant.config import SensorsConfig

    ns = example(2)
    yield ns
    from hylos_sim.control.ports import SENSOR_FIELDS

    del sensors.SENSORS["sonar"], SensorsConfig.TABLES["sonar"]
    SENSOR_FIELDS.discard("sonar")


def test_a_terrain_kind_is_one_class(terrain_kind):
    from hylos_sim.world.terrain import build_terrain

    sc = load_scenario(FLAT, {"terrain.kind": "washboard", "terrain.wavelength": 0.3, "terrain.amplitude": 0.005,
                              "run.duration": 1.0})
    assert type(sc.terrain).__name__ == "WashboardTerrain" and sc.as_run()["terrain"]["wavelength"] == 0.3
    t = build_terrain(sc.terrain)
    x = np.arange(-6, 7) * t.cell[0]  # at the grid's points: MuJoCo's surface interpolates between them
    y = np.full_like(x, -sc.terrain.size[1] / 2 + 10 * t.cell[1])
    np.testing.assert_allclose(t.height(x, y), 0.005 * np.sin(2 * np.pi * x / 0.3), atol=1e-12)
    assert Simulation(sc).run().error is None  # MuJoCo drives over it
    with pytest.raises(ConfigError, match=r"terrain\.wavelength: must be greater than 0"):
        load_scenario(FLAT, {"terrain.kind": "washboard", "terrain.wavelength": 0.0})


def test_a_metric_is_one_entry(metric, capsys):
    from hylos_sim.cli import main

    sc = load_scenario(FLAT, {"run.duration": 7.0, "bounds.max.height_error_max_m": 1e-9})
    out = Simulation(sc).run()
    value = out.metrics["height_error_max_m"]
    assert 0.0 < value < 0.05  # the platform's height moves a little while it drives
    from hylos_sim.sim.metrics import check_bounds

    (broken,) = [f for f in check_bounds(out.metrics, out.series, sc.bounds.max, sc.bounds.min)
                 if f.name == "height_error_max_m"]
    assert broken.time is not None and broken.time >= sc.bounds.settle_time  # per tick: located
    assert main(["list", "--metrics"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "height_error_max_m" in ln)
    assert " m " in line and "lower" in line and "tick" in line
    with pytest.raises(ConfigError, match=r"bounds\.max\.height_error_max_n: is not a metric"):
        load_scenario(FLAT, {"bounds.max.height_error_max_n": 1.0})


def test_a_sensor_is_one_class_and_changes_nothing_else(sensor):
    def run(over):
        sim = Simulation(load_scenario(FLAT, {"run.duration": 2.0, **over}))
        seen = []
        step = sim.controller.step
        sim.controller.step = lambda m: (seen.append(m.sonar), step(m))[1]
        return sim, sim.run(), seen

    sim, on, seen = run({"sensors.sonar.enabled": True, "sensors.sonar.noise": 0.0})
    heights = np.array(seen)
    assert len(heights) == 20 and np.all((heights > 0.1) & (heights < 1.0))  # the IMU's height above flat ground
    assert sim.scenario.as_run()["sensors"]["sonar"] == {"enabled": True, "noise": 0.0}
    _, noisy, _ = run({"sensors.sonar.enabled": True})
    _, off, seen_off = run({})
    assert seen_off == [None] * 20
    # the sensor's noise is its own stream: the run is bit-identical with it on, off, or noisy
    for k, v in off.metrics.items():
        assert np.array_equal(v, on.metrics[k], equal_nan=True) and np.array_equal(v, noisy.metrics[k], equal_nan=True), k
    with pytest.raises(ConfigError, match=r"sensors\.sonar\.noise: must be at least 0"):
        load_scenario(FLAT, {"sensors.sonar.noise": -1.0})
    with pytest.raises(AttributeError, match="no field or registered sensor 'sonr'"):
        getattr(sim.sensors.read(sim.data, sim.idx), "sonr")  # noqa: B009 (the misspelt name is the point)

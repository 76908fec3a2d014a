"""The sweep's plot answers the sweep's question: each metric against each varied key (a heat map
for two keys on a grid), the bound drawn, the worst runs labelled, axes with units and integer counts.
The figure is checked through matplotlib's objects, not its pixels."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from hylos_sim.sweep.plots import metrics_to_plot, plot_summary, summary_figure, varied_keys  # noqa: E402

BOUNDS = {"max": {"pitch_error_max_deg": 2.0, "cross_track_max_m": 0.1}, "min": {}}


def row(i, overrides, pitch, roll=0.5, cross=0.01):
    passed = pitch <= 2.0 and cross <= 0.1
    return {"run_id": f"{i:012x}", "overrides": {"run.duration": 20.0, **overrides}, "error": None,
            "failures": [] if passed else ["pitch"], "passed": passed,
            "metrics": {"pitch_error_max_deg": pitch, "roll_error_max_deg": roll, "cross_track_max_m": cross,
                        "distance_m": 3.0}}


def texts(ax):
    return [t.get_text() for t in ax.texts]


def horizontal_lines_at(ax, y):
    return [ln for ln in ax.lines if np.allclose(ln.get_ydata(), y)]


def test_one_key_each_metric_against_it_with_the_bound_and_the_worst_seeds():
    rows = [row(s, {"run.seed": s}, pitch=1.0 + 0.1 * s) for s in range(15)]  # seeds 11-14 break the 2.0 bound
    assert varied_keys(rows) == ["run.seed"]  # run.duration is the same in every run: not varied
    assert metrics_to_plot(rows, BOUNDS) == ["pitch_error_max_deg", "roll_error_max_deg", "cross_track_max_m"]
    fig = summary_figure(rows, BOUNDS, "seeds")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 3
    pitch = axes[0]
    assert pitch.get_xlabel() == "run.seed" and pitch.get_ylabel() == "pitch_error_max_deg (deg)"
    assert horizontal_lines_at(pitch, 2.0)  # the bound, drawn
    assert axes[2].get_ylabel() == "cross_track_max_m (m)" and horizontal_lines_at(axes[2], 0.1)
    assert not axes[1].lines  # roll has no bound here: no line
    assert set(texts(pitch)) == {"seed 14", "seed 13", "seed 12"}  # the worst three, by their seed
    ticks = pitch.get_xticks()
    assert np.allclose(ticks, np.round(ticks))  # integer seeds: integer ticks
    colors = pitch.collections[0].get_facecolors()
    assert len({tuple(c) for c in colors}) == 2  # kept and broke their bounds, told apart
    assert "11 of 15 runs kept their bounds" in fig._suptitle.get_text()  # seeds 0-10: pitch <= 2.0


def test_two_keys_on_a_grid_give_a_heat_map_with_the_bound_on_its_colour_bar():
    rows = []
    for i, (rate, noise) in enumerate((r, n) for r in (5.0, 10.0, 20.0) for n in (0.0, 0.25)):
        rows.append(row(i, {"run.control_rate": rate, "sensors.inclinometer.noise_deg": noise}, pitch=rate / 5 + noise))
    fig = summary_figure(rows, BOUNDS)
    heat = [ax for ax in fig.axes if ax.images]
    assert len(heat) == 3  # one per metric
    pitch = heat[0]
    assert pitch.get_xlabel() == "run.control_rate" and pitch.get_ylabel() == "sensors.inclinometer.noise_deg"
    grid = pitch.images[0].get_array()
    assert grid.shape == (2, 3) and grid[1, 2] == pytest.approx(4.25)  # rate 20, noise 0.25
    assert [t.get_text() for t in pitch.get_xticklabels()] == ["5", "10", "20"]
    cbar = next(ax for ax in fig.axes if ax.get_ylabel() == "pitch_error_max_deg (deg)" and not ax.images)
    assert horizontal_lines_at(cbar, 2.0)  # the bound on the colour bar
    outlined = [p for p in pitch.patches if p.get_fill() is False]
    assert len(outlined) == int(np.sum(grid > 2.0)) == 3  # the cells past the bound


def test_a_key_of_vectors_is_drawn_on_labelled_ticks():
    gains = [[1.0, 1.0], [2.0, 2.0], [4.0, 2.0]]
    rows = [row(i, {"controller.kp": g}, pitch=1.0 + i) for i, g in enumerate(gains)]
    fig = summary_figure(rows, BOUNDS)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["[1,1]", "[2,2]", "[4,2]"]
    assert set(texts(ax)) == {rows[i]["run_id"][:7] for i in range(3)}  # no seed: labelled by run id


def test_nothing_varied_gives_histograms_counting_runs_on_integer_ticks(tmp_path):
    rows = [row(i, {}, pitch=1.0 + 0.05 * i) for i in range(7)]
    fig = summary_figure(rows, BOUNDS)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert all(ax.get_ylabel() == "runs" for ax in axes)
    ticks = axes[0].get_yticks()
    assert np.allclose(ticks, np.round(ticks))
    assert [ln for ln in axes[0].lines if np.allclose(ln.get_xdata(), 2.0)]  # the bound, vertical here
    out = tmp_path / "p.png"
    plot_summary(rows, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

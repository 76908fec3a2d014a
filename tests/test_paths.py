"""The reference path's cross-track distance: exact against a brute-force distance to every segment,
straight paths without a k-d tree (no SciPy import in a sweep worker for them)."""

import subprocess
import sys

import numpy as np
import pytest

from hylos_sim.world.paths import ArcPath, LinePath, ReferencePath, WaypointsPath, build_path


def brute_force(path: ReferencePath, q: np.ndarray) -> np.ndarray:
    pts = np.stack([path.x, path.y], axis=1)
    a, e = pts[:-1], np.diff(pts, axis=0)
    ee = np.einsum("ij,ij->i", e, e)
    out = np.full(len(q), np.inf)
    for k, p in enumerate(q):
        s = np.clip(np.einsum("ij,ij->i", p - a, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        out[k] = np.min(np.hypot(*(p - (a + s[:, None] * e)).T))
    return out


@pytest.mark.parametrize("cfg", [LinePath(length=10.8), LinePath(length=3.0, heading_deg=33.0),
                                 ArcPath(radius=2.0, angle_deg=120.0),
                                 WaypointsPath(points=[[1.0, 0.0, 0.0], [1.0, 1.0, 90.0], [0.0, 1.0, 180.0]])])
def test_cross_track_is_the_distance_to_the_polyline(cfg):
    path = build_path(cfg, (-1.0, 0.5, 0.3))
    rng = np.random.default_rng(0)
    lo, hi = np.array([path.x.min(), path.y.min()]) - 1.0, np.array([path.x.max(), path.y.max()]) + 1.0
    q = rng.uniform(lo, hi, (200, 2))
    np.testing.assert_allclose(path.cross_track(q[:, 0], q[:, 1]), brute_force(path, q), atol=1e-9)
    straight = isinstance(cfg, LinePath)
    assert (path._polyline()[1] is None) == straight  # a tree only for a curved path


def test_a_line_back_and_forth_is_one_segment():
    x = np.array([0.0, 1.0, 2.0, 1.0, 0.5])
    path = ReferencePath(np.arange(5.0), x, 0.5 * x, np.zeros(5))
    q = np.array([[3.0, 1.5], [-1.0, 0.0], [1.0, 2.0]])
    np.testing.assert_allclose(path.cross_track(q[:, 0], q[:, 1]), brute_force(path, q), atol=1e-12)


def test_straight_paths_import_no_scipy():
    code = ("import sys; from hylos_sim.world.paths import LinePath, build_path; "
            "p = build_path(LinePath(length=4.0), (0.0, 0.0, 0.0)); p.cross_track([1.0], [0.2]); "
            "print('scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def test_a_path_that_creeps_and_returns_is_a_point_not_a_nan():
    x = np.array([0.0, 0.9e-9, 1.8e-9, 0.0])
    path = ReferencePath(np.arange(4.0), x, np.zeros(4), np.zeros(4))
    d = path.cross_track([1.0, 0.0], [0.0, 2.0])
    np.testing.assert_allclose(d, [1.0, 2.0], atol=1e-8)

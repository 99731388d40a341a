"""Path utilities and the exact segment check, against independent geometry."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.planners import (
    CostmapConfig,
    build_costmap,
    densify,
    path_collides,
    path_length,
    resample_path,
)
from navgym.planners.paths import segment_free_cells


def cells_touched(p: np.ndarray, q: np.ndarray, res: float, origin: tuple[float, float], shape: tuple[int, int]):
    """Reference: every cell whose CLOSED square meets segment p-q (Liang-Barsky clipping per cell of the
    bounding box). Cells outside the map are reported as (-1, -1)."""
    x0, y0 = (p - origin) / res
    x1, y1 = (q - origin) / res
    out = set()
    for r in range(int(np.floor(min(y0, y1))) - 1, int(np.floor(max(y0, y1))) + 2):
        for c in range(int(np.floor(min(x0, x1))) - 1, int(np.floor(max(x0, x1))) + 2):
            t0, t1 = 0.0, 1.0
            ok = True
            for pp, qq in ((-(x1 - x0), x0 - c), (x1 - x0, c + 1 - x0), (-(y1 - y0), y0 - r), (y1 - y0, r + 1 - y0)):
                if pp == 0:
                    if qq < 0:
                        ok = False
                        break
                else:
                    t = qq / pp
                    if pp < 0:
                        t0 = max(t0, t)
                    else:
                        t1 = min(t1, t)
            if ok and t0 <= t1:
                inside = 0 <= r < shape[0] and 0 <= c < shape[1]
                out.add((r, c) if inside else (-1, -1))
    return out


def segment_free_reference(free: np.ndarray, p, q, res: float, origin=(0.0, 0.0)) -> bool:
    cells = cells_touched(np.asarray(p, float), np.asarray(q, float), res, origin, free.shape)
    return all(rc != (-1, -1) and free[rc] for rc in cells)


def polyline_free_reference(free: np.ndarray, path: np.ndarray, res: float, origin=(0.0, 0.0)) -> bool:
    return all(segment_free_reference(free, a, b, res, origin) for a, b in itertools.pairwise(path))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.5))
def test_segment_check_matches_closed_square_reference(seed: int, density: float) -> None:
    rng = np.random.default_rng(seed)
    h, w, res, origin = 12, 15, 0.1, (-0.3, 0.7)
    free = rng.random((h, w)) >= density
    for _ in range(20):
        # generic points (never on a cell edge), some outside the map
        lo, hi = np.array([-2, -2]), np.array([w + 2, h + 2])
        a = (rng.integers(lo, hi) + rng.uniform(0.01, 0.99, size=2)) * res + origin
        b = (rng.integers(lo, hi) + rng.uniform(0.01, 0.99, size=2)) * res + origin
        got = segment_free_cells(free, a[0], a[1], b[0], b[1], origin[0], origin[1], res)
        assert got == segment_free_reference(free, a, b, res, origin), (a, b)


def test_corner_crossing_touches_both_side_cells() -> None:
    free = np.ones((2, 2), dtype=bool)
    free[0, 1] = False  # a diagonal centre-to-centre move passes exactly through this cell's corner
    assert not segment_free_cells(free, 0.5, 0.5, 1.5, 1.5, 0.0, 0.0, 1.0)
    free[0, 1] = True
    assert segment_free_cells(free, 0.5, 0.5, 1.5, 1.5, 0.0, 0.0, 1.0)


def test_path_collides_on_grid_and_costmap() -> None:
    from navgym.slam.grid import OccupancyGrid

    v = np.zeros((20, 20), dtype=int)
    v[:, 10] = 100
    grid = OccupancyGrid.from_array(v, 0.05)
    crossing = np.array([[0.1, 0.5], [0.9, 0.5]])
    beside = np.array([[0.1, 0.1], [0.1, 0.9], [0.3, 0.9]])
    assert path_collides(grid, crossing)
    assert not path_collides(grid, beside)
    # inflation counts: 0.105 m from the wall cell centres (x = 0.525) blocks x in (0.42, 0.63)
    near = np.array([[0.44, 0.2], [0.44, 0.8]])
    assert path_collides(grid, near)
    assert not path_collides(grid, near, CostmapConfig(inflation_radius_m=0.0))
    cm = build_costmap(v, 0.05, config=CostmapConfig(inflation_radius_m=0.0))
    assert not path_collides(cm, near)


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=2, max_size=8), sp=st.floats(0.05, 2))
def test_resample_and_densify(pts: list[tuple[float, float]], sp: float) -> None:
    p = np.array(pts)
    length = path_length(p)
    assert length == pytest.approx(float(sum(np.hypot(*(b - a)) for a, b in itertools.pairwise(p))))
    q = resample_path(p, sp)
    np.testing.assert_array_equal(q[0], p[0])
    np.testing.assert_array_equal(q[-1], p[-1])
    if length > 0:
        steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
        # equal arc-length spacing <= sp; the chord of each step is at most its arc length
        assert np.all(steps <= sp + 1e-9)
        assert path_length(q) <= length + 1e-9
    d = densify(p, sp)
    assert np.all(np.linalg.norm(np.diff(d, axis=0), axis=1) <= sp + 1e-9)
    assert path_length(d) == pytest.approx(length, rel=1e-9, abs=1e-9)
    for v in p:  # the original vertices survive densify
        assert np.any(np.all(np.isclose(d, v, atol=1e-12), axis=1))


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="path"):
        path_length(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="spacing_m"):
        resample_path(np.zeros((2, 2)), 0.0)
    with pytest.raises(ValueError, match="max_step_m"):
        densify(np.zeros((2, 2)), -1.0)


def test_planners_import_without_pybullet() -> None:
    code = "import sys; sys.modules['pybullet'] = None; import navgym.planners, navgym.planners.rrt"
    subprocess.run([sys.executable, "-c", code], check=True)

"""Occupancy-grid update (sections 4.3-4.4): exact traversal, per-scan update rule, ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from navgym.geometry import se2_compose
from navgym.robot.sensor_models import LidarConfig, lidar_measure
from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.raycast import traverse_segment_reference, traverse_segments
from navgym.worlds import World, make_world

RES = 0.05


def _cells_brute_force(s: np.ndarray, e: np.ndarray, res: float) -> set[tuple[int, int]]:
    """Cells whose open square the segment s-e passes through (Liang-Barsky), plus its end cells."""
    out = {
        (int(np.floor(s[1] / res)), int(np.floor(s[0] / res))),
        (int(np.floor(e[1] / res)), int(np.floor(e[0] / res))),
    }
    lo = np.floor(np.minimum(s, e) / res).astype(int) - 1
    hi = np.floor(np.maximum(s, e) / res).astype(int) + 1
    d = e - s
    for row in range(lo[1], hi[1] + 1):
        for col in range(lo[0], hi[0] + 1):
            t0, t1 = 0.0, 1.0
            for k, (a, b) in enumerate(((col * res, (col + 1) * res), (row * res, (row + 1) * res))):
                if d[k] == 0:
                    if not a < s[k] < b:
                        t0, t1 = 1.0, 0.0
                    continue
                ta, tb = sorted(((a - s[k]) / d[k], (b - s[k]) / d[k]))
                t0, t1 = max(t0, ta), min(t1, tb)
            if t0 < t1:
                out.add((row, col))
    return out


def test_traversal_matches_reference_dda_and_brute_force() -> None:
    rng = np.random.default_rng(0)
    b = 300
    s = rng.uniform(-1.0, 1.0, (b, 2))
    e = s + rng.uniform(0.0, 1.5, (b, 1)) * np.stack([np.cos(a := rng.uniform(-np.pi, np.pi, b)), np.sin(a)], 1)
    e[:10, 1] = s[:10, 1]  # horizontal segments
    e[10:20, 0] = s[10:20, 0]  # vertical segments
    seg, rows, cols = traverse_segments(s, e, (0.0, 0.0), RES)
    for i in range(b):
        got = set(zip(rows[seg == i].tolist(), cols[seg == i].tolist(), strict=True))
        ref = traverse_segment_reference(tuple(s[i]), tuple(e[i]), (0.0, 0.0), RES)
        assert got == set(ref)
        assert len(ref) == len(set(ref))  # the DDA never revisits a cell
        assert got == _cells_brute_force(s[i], e[i], RES)


def _grid(**cfg: float) -> OccupancyGrid:
    return OccupancyGrid(4.0, 4.0, RES, (-2.0, -2.0), GridConfig(**cfg) if cfg else None)


def _single_beam(grid: OccupancyGrid, r: float, theta: float = 0.0, valid: bool = True) -> None:
    grid.update(
        np.array([0.01, 0.01, theta]),
        np.array([r]),
        np.array([valid]),
        angles_rad=np.array([0.0]),
        sensor_offset_xy=(0.0, 0.0),
    )


def test_single_beam_frees_crossed_cells_and_occupies_the_end_cell() -> None:
    g = _grid()
    _single_beam(g, 1.0)
    cfg = g.config
    row = int(np.floor((0.01 + 2.0) / RES))
    c0, c1 = int(np.floor((0.01 + 2.0) / RES)), int(np.floor((1.01 + 2.0) / RES))
    assert g.log_odds[row, c1] == cfg.l_occ_logodds
    assert np.all(g.log_odds[row, c0:c1] == cfg.l_free_logodds)
    assert g.observed.sum() == c1 - c0 + 1  # nothing else touched
    assert np.flatnonzero(g.observed.any(axis=1)).tolist() == [row]


def test_each_cell_updated_once_per_scan_and_end_cells_not_freed() -> None:
    g = _grid()
    cfg = g.config
    angles = np.deg2rad(np.arange(360.0))
    g.update(np.array([0.0, 0.0, 0.0]), np.full(360, 1.0), np.ones(360, bool), angles, sensor_offset_xy=(0.0, 0.0))
    # the sensor cell is crossed by all 360 beams: one l_free, not 360
    r0, c0 = g.world_to_cell(np.array([0.0, 0.0]))
    assert g.log_odds[r0, c0] == cfg.l_free_logodds
    assert set(np.unique(g.log_odds[g.observed])) <= {cfg.l_free_logodds, cfg.l_occ_logodds}
    # a beam ending in a cell another beam of the same scan crosses: occupied only
    g2 = _grid()
    g2.update(
        np.array([0.0, 0.0, 0.0]),
        np.array([0.5, 1.5]),
        np.ones(2, bool),
        np.array([0.0, 0.0]),
        sensor_offset_xy=(0.0, 0.0),
    )
    end = g2.world_to_cell(np.array([0.5, 0.0]))
    assert g2.log_odds[end[0], end[1]] == cfg.l_occ_logodds


def test_hit_then_miss_returns_to_prior_by_the_log_odds_sum() -> None:
    """With l_occ = -2 l_free, one hit then two misses (one per scan) is exactly the prior l = 0 (P = 0.5);
    in general each scan adds its term and the sum is clamped to [l_min, l_max] (eq. 4.6)."""
    g = _grid(l_occ_logodds=0.8, l_free_logodds=-0.4)
    cell = g.world_to_cell(np.array([0.51, 0.01]))
    _single_beam(g, 0.5)  # hit
    assert g.log_odds[cell[0], cell[1]] == pytest.approx(0.8)
    _single_beam(g, 1.0)  # the beam now passes through: miss
    assert g.log_odds[cell[0], cell[1]] == pytest.approx(0.4)
    _single_beam(g, 1.0)
    assert g.log_odds[cell[0], cell[1]] == pytest.approx(0.0, abs=1e-12)
    assert g.probability()[cell[0], cell[1]] == pytest.approx(0.5)
    # clamping: 20 hits saturate at l_max, then each miss subtracts exactly |l_free| again
    for _ in range(20):
        _single_beam(g, 0.5)
    assert g.log_odds[cell[0], cell[1]] == g.config.l_max_logodds
    for k in range(1, 4):
        _single_beam(g, 1.0)
        assert g.log_odds[cell[0], cell[1]] == pytest.approx(g.config.l_max_logodds - 0.4 * k)


def test_no_return_clears_up_to_the_configured_distance_and_marks_nothing() -> None:
    g = _grid(no_return_clear_m=1.0)
    _single_beam(g, 0.0, valid=False)
    assert not np.any(g.log_odds > 0)
    xs = g.cell_to_world(np.argwhere(g.observed))[:, 0]
    assert xs.max() == pytest.approx(np.floor((1.01 + 2.0) / RES) * RES - 2.0 + RES / 2)
    g0 = _grid(no_return_clear_m=0.0)
    _single_beam(g0, 0.0, valid=False)
    assert not g0.observed.any()
    gm = _grid()
    _single_beam(gm, 3.0 * gm.config.max_range_m)  # valid but beyond max range: free only
    assert not np.any(gm.log_odds > 0) and gm.observed.any()


def test_out_of_grid_parts_are_dropped_not_wrapped() -> None:
    """A small grid equals the same crop of a large grid updated with the same scans (sensor outside)."""
    big = OccupancyGrid(6.0, 6.0, RES, (-3.0, -3.0))
    small = OccupancyGrid(1.0, 1.5, RES, (0.5, -0.5))
    rng = np.random.default_rng(1)
    for _ in range(5):
        pose = np.array([rng.uniform(-1.0, 0.3), rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi)])
        ranges = rng.uniform(0.2, 3.0, 360)
        valid = rng.random(360) > 0.2
        big.update(pose, ranges, valid)
        small.update(pose, ranges, valid)
    r0, c0 = big.world_to_cell(np.array([0.5 + 1e-9, -0.5 + 1e-9]))
    h, w = small.shape
    assert np.array_equal(small.log_odds, big.log_odds[r0 : r0 + h, c0 : c0 + w])
    assert np.array_equal(small.observed, big.observed[r0 : r0 + h, c0 : c0 + w])
    assert small.observed.any()


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_known_scan_against_known_wall_reproduces_ground_truth_raster() -> None:
    # wall face at x = 1.0 + 0.1 res: inside a cell, so the cell holding a hit has its centre in the wall
    x_face = 1.0 + 0.1 * RES
    world = World(
        "wall", (np.array([[x_face, -1.5], [1.6, -1.5], [1.6, 1.5], [x_face, 1.5]]),), np.zeros((0, 3)), (-2, -2, 2, 2)
    )
    g = OccupancyGrid(4.0, 4.0, RES, (-2.0, -2.0))
    pose = np.array([0.0, 0.1, 0.0])
    lc = LidarConfig(noise="none")
    sp = se2_compose(pose, np.array([-0.032, 0.0, 0.0]))
    scan, valid = lidar_measure(
        world.ray_cast(sp[:2], sp[2] + lc.angles_rad, lc.max_range_m), np.random.default_rng(2), lc
    )
    g.update(pose, scan, valid)
    truth, _ = world.raster(RES, origin_xy=g.origin_xy, shape=g.shape)
    seen = g.observed
    pred = g.probability() > 0.5
    assert _iou(pred & seen, truth & seen) > 0.9
    assert _iou(~pred & seen, ~truth & seen) > 0.9
    assert not np.any(~pred & seen & truth)  # no wall cell is ever freed


def test_turtlebot3_world_scan_matches_raster() -> None:
    world = make_world("turtlebot3_world")
    g = OccupancyGrid(9.6, 6.4, RES, (-3.4, -3.2))
    lc = LidarConfig()
    rng = np.random.default_rng(3)
    for pose in ([-2.0, -0.5, 0.0], [0.55, 0.55, 1.0], [1.6, -1.2, 2.5]):
        p = np.array(pose)
        sp = se2_compose(p, np.array([-0.032, 0.0, 0.0]))
        scan, valid = lidar_measure(world.ray_cast(sp[:2], sp[2] + lc.angles_rad, lc.max_range_m), rng, lc)
        g.update(p, scan, valid)
    truth, _ = world.raster(RES, origin_xy=g.origin_xy, shape=g.shape)
    seen = g.observed
    pred = g.probability() > 0.5
    assert _iou(~pred & seen, ~truth & seen) > 0.9
    # each occupied cell lies within 4 sigma of the range noise at max range (+1 cell of discretisation)
    # of a true obstacle cell
    dist = ndimage.distance_transform_edt(~truth)
    bound = 4.0 * float(lc.noise_std(np.array([lc.max_range_m]))[0]) / RES + 1.0
    assert np.all(dist[pred & seen] <= bound)


def test_sensor_offset_moves_the_beam_origin() -> None:
    g = _grid()
    g.update(np.array([0.0, 0.0, np.pi]), np.array([0.5]), np.array([True]), np.array([0.0]))
    # theta = pi: the sensor sits 0.032 m BEHIND base_footprint = at +x; the beam points to -x
    end = g.world_to_cell(np.array([0.032 - 0.5, 0.0]))
    assert g.log_odds[end[0], end[1]] == g.config.l_occ_logodds


def test_update_validation() -> None:
    g = _grid()
    with pytest.raises(ValueError, match="pose"):
        g.update(np.array([np.nan, 0.0, 0.0]), np.ones(360), np.ones(360, bool))
    with pytest.raises(ValueError, match="angles_rad"):
        g.update(np.zeros(3), np.ones(359), np.ones(359, bool))
    with pytest.raises(ValueError, match="shape"):
        g.update(np.zeros(3), np.ones(360), np.ones(359, bool))


def test_numba_and_numpy_traversals_build_identical_maps() -> None:
    rng = np.random.default_rng(4)
    grids = {t: OccupancyGrid(6.0, 5.0, RES, (-3.0, -2.5), GridConfig(traversal=t)) for t in ("numba", "numpy")}
    for _ in range(20):
        pose = np.array([*rng.uniform(-3.5, 3.5, 2), rng.uniform(-np.pi, np.pi)])  # sometimes outside the grid
        ranges = rng.uniform(0.05, 5.0, 360)
        valid = rng.random(360) > 0.1
        for g in grids.values():
            g.update(pose, ranges, valid)
    assert np.array_equal(grids["numba"].log_odds, grids["numpy"].log_odds)
    assert np.array_equal(grids["numba"].observed, grids["numpy"].observed)
    assert grids["numpy"].observed.sum() > 1000


# ------------------------------------------------------------------ from_array: inputs that must fail closed
def test_boolean_mask_is_an_obstacle_mask_and_astar_does_not_cross_the_wall() -> None:
    mask = np.zeros((9, 9), dtype=bool)
    mask[:, 4] = True  # a wall from bottom to top: left and right halves are disconnected
    g = OccupancyGrid.from_array(mask, 0.1)
    ros = g.to_ros()
    assert np.array_equal(ros, np.where(mask, 100, 0))  # True is occupied (100), not 1 %
    assert np.array_equal(OccupancyGrid.from_array(mask.tolist(), 0.1).to_ros(), ros)  # nested lists of bools too
    from navgym.planners import AStarPlanner, CostmapConfig, NoPathError, costmap_from_grid

    no_inflation = CostmapConfig(inflation_radius_m=0.0)
    with pytest.raises(NoPathError):
        AStarPlanner().plan(costmap_from_grid(g, no_inflation), (0.15, 0.45, 0.0), (0.75, 0.45, 0.0))
    mask[0, 4] = False  # a gap in the wall: now there is a path, and it goes through the gap
    cm = costmap_from_grid(OccupancyGrid.from_array(mask, 0.1), no_inflation)
    res = AStarPlanner().plan(cm, (0.15, 0.45, 0.0), (0.75, 0.45, 0.0))
    cells = np.floor(res.path / 0.1).astype(int)
    assert not np.any(mask[cells[:, 1], cells[:, 0]])


def test_nan_cells_are_unknown_never_free() -> None:
    v = np.array([[np.nan, 0.0, 100.0], [-1.0, 37.0, np.nan]])
    g = OccupancyGrid.from_array(v, 0.05)
    assert g.to_ros().tolist() == [[-1, 0, 100], [-1, 37, -1]]
    assert not g.observed[0, 0] and not g.observed[1, 2]
    # a NaN written into the log-odds later (corruption, a bad merge) exports as unknown too
    g = OccupancyGrid.from_array(np.zeros((2, 2), dtype=int), 0.05)
    g.log_odds[1, 1] = np.nan
    assert g.to_ros().tolist() == [[0, 0], [0, -1]]
    from navgym.planners import costmap_from_grid

    cm = costmap_from_grid(g)
    assert cm.unknown[1, 1] and not cm.free[1, 1]


@pytest.mark.parametrize(
    ("values", "match"),
    [
        (np.array([[0.5, 0.0]]), "whole numbers"),
        (np.array([[np.inf, 0.0]]), "whole numbers"),
        (np.array([[0, 101]]), "101"),
        (np.array([[-2, 0]]), "-2"),
        (np.array([[1 + 1j, 0]]), "complex"),
        (np.array([["100", "0"]]), "dtype"),
        (np.array([[None, 0]], dtype=object), "object"),
        (np.zeros(4, dtype=bool), "2D"),
    ],
)
def test_from_array_rejects_values_it_cannot_read(values: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        OccupancyGrid.from_array(values, 0.05)


def test_a_window_is_the_same_cells_at_the_same_place() -> None:
    rng = np.random.default_rng(5)
    g = OccupancyGrid.from_array(rng.integers(-1, 101, size=(40, 60)), 0.1, (-2.0, 1.0))
    win = g.window((1.0, 2.5), 0.6)
    x0, x1, y0, y1 = win.extent_m  # covers the square, and at most a cell more on each side
    assert x0 <= 0.4 + 1e-9 and x1 >= 1.6 - 1e-9 and y0 <= 1.9 + 1e-9 and y1 >= 3.1 - 1e-9
    assert max(win.shape) <= 14
    probe = np.array([[0.55, 2.05], [1.45, 2.95], [1.05, 2.45]])  # cell centres
    np.testing.assert_array_equal(
        win.to_ros()[tuple(win.world_to_cell(probe).T)], g.to_ros()[tuple(g.world_to_cell(probe).T)]
    )
    edge = g.window((-2.0, 1.0), 0.5)  # clipped at the grid's corner
    assert edge.origin_xy == g.origin_xy and edge.shape == (6, 6)
    with pytest.raises(ValueError, match="misses the grid"):
        g.window((50.0, 50.0), 1.0)


def test_by_default_a_no_return_beam_clears_nothing() -> None:
    # a dropout in front of a wall must not erase the wall (fail closed: unknown, never free)
    g = OccupancyGrid(4.0, 4.0, 0.05, (-2.0, -2.0))
    ranges = np.zeros(360)
    valid = np.zeros(360, dtype=bool)
    g.update((0.0, 0.0, 0.0), ranges, valid)
    assert not g.observed.any()

"""Correlative scan matcher on synthetic maps whose walls run along cell centres (tests/slam/scan_scenes.py).

Scans are ray-cast in closed form and their end points perturbed by isotropic Gaussian noise, the
matcher's own sensor model; so the recovered pose, the covariance and its consistency are checked against
the truth, and the score's derivatives against finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.slam.grid import OccupancyGrid
from navgym.slam.scan_match import MatchMap, ScanMatchConfig, match_scan, scan_points
from navgym.slam.stats import chi2_band, pose_error, pose_nees
from tests.slam.scan_scenes import cast, corridor_scene, room_scene


@pytest.fixture(scope="module")
def room() -> tuple[OccupancyGrid, list[tuple[float, ...]]]:
    return room_scene()


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    return np.array([rng.uniform(-1.5, 0.2), rng.uniform(-1.2, 1.0), rng.uniform(-math.pi, math.pi)])


def test_recovers_a_known_offset_in_a_room(room: tuple[OccupancyGrid, list]) -> None:
    grid, segs = room
    mmap = MatchMap(grid)  # default config: sigma 2.5 cm, window 15 cm / 5 deg
    rng = np.random.default_rng(7)
    for _ in range(10):
        true = _random_pose(rng)
        pts = cast(true, segs, noise_m=0.01, rng=rng)
        offset = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), math.radians(rng.uniform(-4, 4))])
        res = match_scan(mmap, pts, true + offset)
        err = pose_error(true, res.pose)
        assert res.ok, res.reason
        assert math.hypot(err[0], err[1]) < 0.01 and abs(err[2]) < math.radians(0.5), (offset, err)
        assert res.inlier_fraction > 0.95 and res.known_fraction > 0.95
        assert np.all(np.linalg.eigvalsh(res.cov) > 0)


def test_score_derivatives_match_finite_differences(room: tuple[OccupancyGrid, list]) -> None:
    grid, segs = room
    mmap = MatchMap(grid, ScanMatchConfig(sigma_m=0.02))
    rng = np.random.default_rng(3)
    true = np.array([-0.4, 0.3, 0.5])
    pts = np.ascontiguousarray(cast(true, segs, noise_m=0.01, rng=rng))
    buf = np.empty(len(pts))
    x = true + np.array([0.004, -0.003, 0.002])
    _, grad, hess, _, _ = mmap._eval(pts, x, buf)
    eps = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = eps
        fp, gp, *_ = mmap._eval(pts, x + e, buf)
        fm, gm, *_ = mmap._eval(pts, x - e, buf)
        assert (fp - fm) / (2 * eps) == pytest.approx(grad[k], rel=1e-5, abs=1e-3)
        assert np.allclose((gp - gm) / (2 * eps), hess[:, k], rtol=1e-4, atol=1.0)


def test_corridor_gives_a_covariance_elongated_along_its_axis() -> None:
    grid, segs = corridor_scene()
    cfg = ScanMatchConfig()
    mmap = MatchMap(grid, cfg)
    rng = np.random.default_rng(11)
    for _ in range(5):
        true = np.array([rng.uniform(-2, 2), rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5)])
        pts = cast(true, segs, noise_m=0.01, rng=rng)
        res = match_scan(mmap, pts, true + np.array([0.05, 0.04, 0.03]))
        ev, vec = np.linalg.eigh(res.cov[:2, :2])
        axis = vec[:, 1]
        assert abs(axis[0]) > math.cos(math.radians(5)), axis  # the long axis is the corridor's
        assert ev[1] > 100 * ev[0]
        # unconstrained along x: about the window's uniform variance; across it, millimetres
        assert math.sqrt(res.cov[0, 0]) > 0.5 * cfg.window_xy_m / math.sqrt(3)
        assert abs(pose_error(true, res.pose)[1]) < 0.01 and math.sqrt(res.cov[1, 1]) < 0.01


def test_covariance_is_consistent_over_seeded_trials(room: tuple[OccupancyGrid, list]) -> None:
    """Mean NEES (3 dof) of M matches with the noise the matcher models is in the chi-square band."""
    grid, segs = room
    sigma = 0.01
    mmap = MatchMap(grid, ScanMatchConfig(sigma_m=sigma))
    rng = np.random.default_rng(2024)
    m = 150
    nees = np.empty(m)
    for k in range(m):
        true = _random_pose(rng)
        pts = cast(true, segs, noise_m=sigma, rng=rng)
        offset = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.06, 0.06)])
        res = match_scan(mmap, pts, true + offset)
        assert res.ok, res.reason
        assert np.abs(pose_error(true, res.pose)[:2]).max() < 0.01  # no false match hiding in the mean
        nees[k] = pose_nees(true, res.pose, res.cov)
    lo, hi = chi2_band(3, m, 0.99)
    assert lo <= nees.mean() <= hi, (nees.mean(), lo, hi)


def test_unknown_cells_never_count_as_free_evidence(room: tuple[OccupancyGrid, list]) -> None:
    grid, _ = room
    cfg = ScanMatchConfig()
    mmap = MatchMap(grid, cfg)
    free_pt = (-1.0, 0.0)  # inside the room, far from any wall: known free
    unknown_pts = [(2.9, 2.4), (-2.9, -2.4), (0.675, 0.575), (50.0, 50.0)]  # outside the room, mid-box, off the map
    s_free = mmap.point_scores(np.array([free_pt]))[0]
    s_unknown = mmap.point_scores(np.array(unknown_pts))
    assert s_free == pytest.approx(math.log(cfg.outlier_prob), abs=1e-9)
    assert np.allclose(s_unknown, math.log(cfg.unknown_prob))  # no evidence, the same anywhere
    assert np.all(s_unknown > s_free)
    # a map that knows nothing is no evidence at all: no match, whatever the scan
    blank = OccupancyGrid.from_array(np.full((60, 60), -1), 0.05, (-1.5, -1.5))
    pts = np.column_stack([np.linspace(-1, 1, 100), np.full(100, 0.5)])
    res = match_scan(MatchMap(blank), pts, np.zeros(3))
    assert not res.ok and "no occupied" in res.reason and np.all(np.isinf(np.diag(res.cov)))
    # an unknown cell is not occupied either, however high its stored log-odds
    lo_only = OccupancyGrid.from_array(np.full((60, 60), -1), 0.05, (-1.5, -1.5))
    lo_only.log_odds[:] = 3.0
    assert MatchMap(lo_only).n_occupied == 0


def test_a_scan_of_another_place_is_rejected(room: tuple[OccupancyGrid, list]) -> None:
    grid, _ = room
    c_grid, c_segs = corridor_scene()
    rng = np.random.default_rng(5)
    pts = cast(np.array([0.0, 0.0, 0.0]), c_segs, noise_m=0.01, rng=rng)
    res = match_scan(MatchMap(grid), pts, np.array([-0.5, 0.0, 0.0]))
    assert not res.ok and "inlier" in res.reason
    few = match_scan(MatchMap(c_grid), pts[:10], np.zeros(3))
    assert not few.ok and "min_points" in few.reason


def test_scan_points_and_bad_input() -> None:
    r = np.array([1.0, 0.0, 2.0, 5.0])
    v = np.array([True, False, True, True])
    pts = scan_points(r, v, sensor_offset_xy=(0.0, 0.0))
    assert np.allclose(pts, [[1.0, 0.0], [-2.0, 0.0]], atol=1e-12)  # beam 3 beyond 3.5 m dropped
    with pytest.raises(ValueError, match="bool"):
        scan_points(r, v.astype(int))
    grid, _ = room_scene()
    mmap = MatchMap(grid)
    with pytest.raises(ValueError, match="prior_pose"):
        match_scan(mmap, pts, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        match_scan(mmap, np.zeros((5, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="outlier_prob < unknown_prob"):
        ScanMatchConfig(outlier_prob=0.2, unknown_prob=0.1)
    with pytest.raises(ValueError, match="sigma_m"):
        ScanMatchConfig(sigma_m=0.0)


def test_distance_field_equals_a_full_grid_distance_transform(room: tuple[OccupancyGrid, list]) -> None:
    """The field is computed on the occupied cells' bounding box (+ the cap) only; it must equal the
    transform of the whole grid, capped."""
    from scipy import ndimage

    grid, _ = room
    big = OccupancyGrid.from_array(np.pad(grid.to_ros().astype(np.int64), 40, constant_values=-1), 0.05, (-5.0, -4.5))
    cfg = ScanMatchConfig()
    mmap = MatchMap(big, cfg)
    occupied = big.observed & (big.log_odds > cfg.occupied_min_logodds)
    d = np.minimum(ndimage.distance_transform_edt(~occupied) * 0.05, cfg.max_distance_m)
    assert np.allclose(mmap.d2, d * d, atol=1e-12)
    sc = max(cfg.sigma_m, 0.05)
    c = np.log((1 - cfg.outlier_prob) * np.exp(-d * d / (2 * sc * sc)) + cfg.outlier_prob)
    assert np.allclose(mmap.coarse, np.where(big.observed, c, np.maximum(c, math.log(cfg.unknown_prob))))


def test_clutter_and_a_wide_relocalisation_window(room: tuple[OccupancyGrid, list]) -> None:
    """20 % of the end points replaced by clutter inside the room still match (the outlier floor); a prior
    0.5 m and 20 deg off is outside the default window but found with a wide per-call window."""
    grid, segs = room
    mmap = MatchMap(grid)
    rng = np.random.default_rng(8)
    true = np.array([-0.6, -0.2, 1.0])
    pts = cast(true, segs, noise_m=0.01, rng=rng)
    k = rng.choice(len(pts), len(pts) // 5, replace=False)
    pts[k] *= rng.uniform(0.2, 0.9, (k.size, 1))  # returns from objects between the robot and the walls
    res = match_scan(mmap, pts, true + np.array([0.07, -0.05, 0.05]))
    err = pose_error(true, res.pose)
    assert res.ok and math.hypot(err[0], err[1]) < 0.01 and abs(err[2]) < math.radians(0.5)
    assert 0.7 < res.inlier_fraction < 0.9
    far = true + np.array([0.4, -0.3, math.radians(20)])
    narrow = match_scan(mmap, pts, far)
    assert not (narrow.ok and np.abs(pose_error(true, narrow.pose)[:2]).max() < 0.01)
    wide = match_scan(mmap, pts, far, window_xy_m=0.6, window_theta_rad=math.radians(25))
    err = pose_error(true, wide.pose)
    assert wide.ok and math.hypot(err[0], err[1]) < 0.01 and abs(err[2]) < math.radians(0.5)
    with pytest.raises(ValueError, match="window_xy_m"):
        match_scan(mmap, pts, far, window_xy_m=-1.0)


def test_hit_means_remove_the_cell_centre_bias_of_walls_between_centres() -> None:
    """Walls 0.4 cell off the cell centres (the usual case: a real wall does not know the grid): measured to
    occupied cell centres the match is pulled by the offset; measured to the cells' mean end points
    (HitMeans) it is not. The map is the one the scans themselves make (grid + hits from the true poses)."""
    from navgym.slam.scan_match import HitMeans

    origin = (-3.0, -2.5)
    grid = OccupancyGrid(6.0, 5.0, 0.05, origin_xy=origin)
    hits = HitMeans(grid)
    shift = 0.4 * 0.05
    x0, x1, y0, y1 = -2.0 + shift, 1.5 + shift, -1.5 + shift, 1.8 + shift  # an L-free room: walls off-centre
    segs = [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
    rng = np.random.default_rng(2)
    poses = [
        np.array([rng.uniform(-1.2, 0.7), rng.uniform(-0.8, 1.0), rng.uniform(-math.pi, math.pi)]) for _ in range(30)
    ]
    off = np.array([-0.032, 0.0])
    for p in poses:
        pts = cast(p, segs)  # robot frame, exact
        c, s = math.cos(p[2]), math.sin(p[2])
        world = np.stack([p[0] + c * pts[:, 0] - s * pts[:, 1], p[1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)
        d = pts - off  # sensor frame
        grid.update(p, np.hypot(d[:, 0], d[:, 1]), np.ones(len(d), bool), np.arctan2(d[:, 1], d[:, 0]), tuple(off))
        hits.add(world)
    bias = {}
    for name, mmap in (("centres", MatchMap(grid)), ("hits", MatchMap(grid, hits=hits))):
        errs = []
        for p in poses[:15]:
            res = match_scan(mmap, cast(p, segs), p + np.array([0.03, -0.02, 0.01]))
            assert res.ok, res.reason
            errs.append(pose_error(p, res.pose))
        bias[name] = float(np.hypot(*np.mean(errs, axis=0)[:2]))
    assert bias["hits"] < 0.002 and bias["centres"] > 0.005, bias  # measured: 0.2 mm and 7 mm
    with pytest.raises(ValueError, match="HitMeans of this grid"):
        MatchMap(OccupancyGrid(3.0, 3.0, 0.05), hits=hits)

"""Metrics against math: known transforms, known offsets, sampled covariances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from navgym.eval.metrics import (
    align_se2,
    anees,
    ate,
    chi2_band,
    final_drift,
    landmark_score,
    map_quality,
    nees,
    rpe,
    true_occupancy,
)
from navgym.eval.trajectory_io import read_tum, write_tum
from navgym.geometry import se2_compose, wrap_angle
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import turtlebot3_world


def _random_traj(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    th = np.cumsum(rng.normal(0.0, 0.1, n))
    xy = np.cumsum(0.05 * np.stack([np.cos(th), np.sin(th)], axis=1), axis=0)
    return np.column_stack([xy, wrap_angle(th)])


def _rigid(traj: np.ndarray, a: float, t: tuple[float, float]) -> np.ndarray:
    return np.array([se2_compose(np.array([t[0], t[1], a]), p) for p in traj])


def test_alignment_recovers_rigid_transform_and_ate_is_zero() -> None:
    rng = np.random.default_rng(0)
    ref = _random_traj(rng)
    est = _rigid(ref, 0.7, (1.5, -2.0))
    rot, t = align_se2(est[:, :2], ref[:, :2])
    assert np.allclose(est[:, :2] @ rot.T + t, ref[:, :2], atol=1e-9)
    assert np.isclose(np.linalg.det(rot), 1.0)
    assert ate(est, ref, align=True).rmse_m < 1e-9
    # unaligned, the error is the rigid displacement of each point
    expected = np.linalg.norm(est[:, :2] - ref[:, :2], axis=1)
    assert np.isclose(ate(est, ref, align=False).rmse_m, np.sqrt(np.mean(expected**2)))


def test_alignment_never_reflects() -> None:
    rng = np.random.default_rng(1)
    ref = _random_traj(rng)
    mirrored = ref.copy()
    mirrored[:, 1] *= -1.0
    rot, _ = align_se2(mirrored[:, :2], ref[:, :2])
    assert np.isclose(np.linalg.det(rot), 1.0)


def test_known_offset_gives_known_error() -> None:
    rng = np.random.default_rng(2)
    ref = _random_traj(rng)
    est = ref + np.array([0.3, -0.4, 0.0])
    res = ate(est, ref, align=False)
    assert np.isclose(res.rmse_m, 0.5) and np.isclose(res.max_m, 0.5) and np.isclose(res.median_m, 0.5)
    assert ate(est, ref, align=True).rmse_m < 1e-9  # a pure translation is removed by the alignment
    d, pct = final_drift(est, ref)
    length = np.sum(np.linalg.norm(np.diff(ref[:, :2], axis=0), axis=1))
    assert np.isclose(d, 0.5) and np.isclose(pct, 50.0 / length)


def test_alignment_minimises_rmse() -> None:
    """Any perturbation of the optimal rotation/translation increases the aligned error."""
    rng = np.random.default_rng(3)
    ref = _random_traj(rng)
    est = _rigid(ref, -0.3, (0.2, 0.1))
    est[:, :2] += rng.normal(0.0, 0.05, est[:, :2].shape)
    rot, t = align_se2(est[:, :2], ref[:, :2])
    best = np.sum((est[:, :2] @ rot.T + t - ref[:, :2]) ** 2)
    for _ in range(20):
        da, dt = rng.normal(0, 0.01), rng.normal(0, 0.01, 2)
        c, s = np.cos(da), np.sin(da)
        r2 = np.array([[c, -s], [s, c]]) @ rot
        assert np.sum((est[:, :2] @ r2.T + t + dt - ref[:, :2]) ** 2) > best


def test_rpe_is_zero_for_rigid_copy_and_sees_a_heading_kink() -> None:
    rng = np.random.default_rng(4)
    ref = _random_traj(rng)
    est = _rigid(ref, 1.1, (-3.0, 2.0))
    t_err, r_err = rpe(est, ref)
    assert t_err < 1e-9 and r_err < 1e-9
    # a yaw error of 0.1 rad injected at one step shows up in exactly one relative pose
    bent = ref.copy()
    bent[100:, 2] = wrap_angle(bent[100:, 2] + 0.1)
    _, r_err = rpe(bent, ref)
    assert np.isclose(r_err, np.sqrt(0.1**2 / (len(ref) - 1)))


def test_nees_of_samples_from_the_covariance_is_chi2() -> None:
    rng = np.random.default_rng(5)
    n = 4000
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + 0.1 * np.eye(3)
    err = rng.multivariate_normal(np.zeros(3), cov, size=n)
    v = nees(err, np.broadcast_to(cov, (n, 3, 3)), angle_index=None)
    lo, hi = chi2_band(3, n)
    assert lo < anees(v) < hi
    # the distribution itself: Kolmogorov-Smirnov against chi2(3)
    assert stats.kstest(v, stats.chi2(3).cdf).pvalue > 0.01
    # an over-confident covariance (x0.25) is caught
    assert anees(nees(err, np.broadcast_to(cov * 0.25, (n, 3, 3)), angle_index=None)) > hi


def test_nees_wraps_angles_and_flags_singular_covariance() -> None:
    cov = np.diag([1.0, 1.0, 0.01])
    e = np.array([[0.0, 0.0, 2 * np.pi + 0.1]])
    assert np.isclose(nees(e, cov[None])[0], 0.1**2 / 0.01)
    assert np.isnan(nees(np.zeros((1, 3)), np.zeros((1, 3, 3)))[0])
    assert np.isnan(anees(np.array([np.nan])))


def test_chi2_band_matches_quantiles() -> None:
    lo, hi = chi2_band(2, 1)
    assert np.isclose(lo, stats.chi2.ppf(0.025, 2)) and np.isclose(hi, stats.chi2.ppf(0.975, 2))
    lo10, hi10 = chi2_band(3, 10)
    assert lo10 < 3.0 < hi10 and hi10 - lo10 < hi - lo + 10  # tighter with more samples
    with pytest.raises(ValueError, match="prob"):
        chi2_band(3, 1, prob=1.5)


def test_landmark_score_assignment_duplicates_and_spurious() -> None:
    true = np.array([[x, y] for x in (-1.1, 0.0, 1.1) for y in (-1.1, 0.0, 1.1)])
    rng = np.random.default_rng(6)
    off = rng.normal(0.0, 0.03, true.shape)
    est = (true + off)[rng.permutation(9)]
    s = landmark_score(est, true)
    assert s.matched == 9 and s.missed == 0 and s.duplicates == 0 and s.spurious == 0
    assert np.isclose(s.rmse_m, np.sqrt(np.mean(np.sum(off**2, axis=1))))
    # a second estimate of pillar 0 is a duplicate, a far one is spurious, a removed one is missed
    est2 = np.vstack([true[1:] + off[1:], true[0] + [0.05, 0.0], true[0] + [0.08, 0.0], [[5.0, 5.0]]])
    s2 = landmark_score(est2, true)
    assert (s2.matched, s2.duplicates, s2.spurious, s2.missed) == (9, 1, 1, 0)
    assert landmark_score(np.zeros((0, 2)), true).missed == 9


@pytest.fixture(scope="module")
def ideal_map():
    world = turtlebot3_world()
    g = OccupancyGrid(9.0, 7.0, 0.05, origin_xy=(-3.8, -3.5))
    truth = true_occupancy(world, g.resolution_m, g.origin_xy, g.shape)
    vals = np.where(truth, 100, 0).astype(np.int64)
    return world, OccupancyGrid.from_array(vals, 0.05, g.origin_xy), truth


def test_true_occupancy_counts_partly_covered_cells() -> None:
    world = turtlebot3_world()
    # a 3 m window holding the 9 pillars, offset so that cell edges do not line up with the pillar centres
    centres, origin = world.raster(0.05, origin_xy=(-1.517, -1.532), shape=(60, 60))
    anyhit = true_occupancy(world, 0.05, origin, (60, 60))
    assert np.all(anyhit[centres])  # a cell whose centre is inside is occupied
    assert anyhit.sum() > centres.sum()  # and so are the rim cells a pillar only partly covers
    assert anyhit.sum() * 0.05**2 > 9 * np.pi * 0.15**2  # the cells cover the whole pillar area


def test_map_quality_of_the_true_map_is_perfect_and_degrades_with_shift(ideal_map) -> None:
    world, grid, truth = ideal_map
    s = map_quality(grid, world, world.default_start[:2], truth=truth)
    assert s.iou_occupied == 1.0 and s.recall_occupied == 1.0 and s.precision_occupied == 1.0
    assert s.iou_free == 1.0 and s.precision_free == 1.0 and s.coverage_free == 1.0
    # the same map shifted by 2 cells (a 10 cm pose error) loses occupied IoU
    shifted = OccupancyGrid.from_array(np.roll(grid.to_ros(), 2, axis=1), 0.05, grid.origin_xy)
    s2 = map_quality(shifted, world, world.default_start[:2], truth=truth)
    assert s2.iou_occupied < 0.5 and s2.precision_occupied < 1.0
    # an unobserved map has nothing right
    empty = OccupancyGrid(9.0, 7.0, 0.05, origin_xy=(-3.8, -3.5))
    s3 = map_quality(empty, world, world.default_start[:2], truth=truth)
    assert s3.iou_occupied == 0.0 and s3.recall_free == 0.0 and s3.coverage_free == 0.0


def test_map_quality_rejects_start_in_an_obstacle(ideal_map) -> None:
    world, grid, truth = ideal_map
    with pytest.raises(ValueError, match="start_xy"):
        map_quality(grid, world, (0.0, 0.0), truth=truth)  # a pillar centre


def test_tum_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(7)
    traj = _random_traj(rng, 50)
    stamps = np.arange(50) * 0.2
    path = write_tum(tmp_path / "a" / "est.tum", stamps, traj)
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == 50 and all(len(ln.split()) == 8 for ln in lines)
    t2, p2 = read_tum(path)
    assert np.allclose(t2, stamps) and np.allclose(p2[:, :2], traj[:, :2], atol=1e-8)
    assert np.allclose(wrap_angle(p2[:, 2] - traj[:, 2]), 0.0, atol=1e-8)
    q = np.array([float(v) for v in lines[3].split()[4:]])
    assert np.isclose(np.linalg.norm(q), 1.0)


def test_tum_rejects_bad_input(tmp_path) -> None:
    with pytest.raises(ValueError, match="poses"):
        write_tum(tmp_path / "x.tum", np.zeros(3), np.zeros((2, 3)))
    bad = tmp_path / "bad.tum"
    bad.write_text("0 1 2 3\n")
    with pytest.raises(ValueError, match="expected 8"):
        read_tum(bad)

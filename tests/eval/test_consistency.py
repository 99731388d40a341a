"""The leave-one-out residual: zero for self-consistent poses, growing with drift (doubled or smeared walls),
blind to time neighbours, and exactly the distance to the nearest cell the other scans' counting map holds
occupied (against a brute-force oracle)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from navgym.eval.consistency import leave_one_out_residual, scan_points_world
from navgym.slam.raycast import traverse_segment_reference

ANGLES = np.deg2rad(np.arange(360.0))


def _room_ranges(pose: np.ndarray, half: float = 2.0) -> np.ndarray:
    """Ranges from ``pose`` to the walls of a square room [-half, half]^2 (exact ray/box intersection)."""
    a = pose[2] + ANGLES
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - pose[0]) / c, (-half - pose[0]) / c)
        ty = np.where(s > 0, (half - pose[1]) / s, (-half - pose[1]) / s)
    return np.minimum(np.abs(tx), np.abs(ty))


def _loop(n: int = 240) -> tuple[np.ndarray, np.ndarray]:
    """Two laps of a 0.8 m circle, one scan a second."""
    t = np.linspace(0, 4 * np.pi, n, endpoint=False)
    poses = np.column_stack([0.8 * np.cos(t), 0.8 * np.sin(t), t + np.pi / 2])
    return poses, np.arange(n) * 1.0


def _over_read(true: np.ndarray, frac: float) -> np.ndarray:
    """Dead reckoning of the loop with every turn over-read by ``frac`` (the Mines logs' ~10 %)."""
    turned = true[:, 2] - true[0, 2]
    th = true[:, 2] + frac * turned
    step = 0.8 * (4 * np.pi / len(true))
    xy = true[0, :2] + np.vstack([[0.0, 0.0], np.cumsum(step * np.column_stack([np.cos(th), np.sin(th)]), 0)[:-1]])
    return np.column_stack([xy, th])


def _points(true: np.ndarray, believed: np.ndarray) -> list[np.ndarray]:
    valid = np.ones(360, dtype=bool)
    return [scan_points_world(b, _room_ranges(p), valid, ANGLES, 0.0) for p, b in zip(true, believed, strict=True)]


def _residual(true: np.ndarray, believed: np.ndarray, stamps: np.ndarray | None, free_space: bool = True) -> float:
    origins = believed[:, :2] if free_space else None  # the laser sits on the pose (offset 0)
    return leave_one_out_residual(_points(true, believed), stamps, origins_xy=origins, window_s=30.0).mean_m


def test_true_poses_are_consistent_and_drift_is_not() -> None:
    true, stamps = _loop()
    exact = _residual(true, true, stamps)
    assert exact < 0.05  # points on the walls, within a cell of the others' walls
    drifted = _residual(true, _over_read(true, 0.10), stamps)
    assert drifted > 3 * exact
    mild = _residual(true, _over_read(true, 0.05), stamps)
    slight = _residual(true, _over_read(true, 0.02), stamps)
    assert exact < slight < mild < drifted  # monotone in the drift


def test_free_space_is_what_exposes_a_smeared_map() -> None:
    """Without the beams' free space, a room smeared by drift is dense with hits everywhere and the nearest-hit
    distance barely grows (why the metric counts pass-throughs); with it, the misplaced walls are free."""
    true, stamps = _loop()
    drift = _over_read(true, 0.10)
    hits_only = _residual(true, drift, stamps, free_space=False) / _residual(true, true, stamps, free_space=False)
    counting = _residual(true, drift, stamps) / _residual(true, true, stamps)
    assert hits_only < 2.0
    assert counting > 3 * hits_only


def _wall_passes(offset_m: float, rng: np.random.Generator) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """A wall drawn densely by 10 scans (t = 0..9 s) from 1 m in front of it and again, ``offset_m`` further
    away, by 10 scans 100 s later: each point's nearest cells are its own pass's, the other pass's wall lies
    beyond them (a truncated nearest-k query scores the cap here)."""
    pts, t, org = [], [], []
    for k in range(20):
        y_wall = 0.0 if k < 10 else offset_m
        x = rng.uniform(-2.0, 2.0, 400)
        pts.append(np.column_stack([x, np.full(400, y_wall) + rng.normal(0, 0.005, 400)]))
        org.append([rng.uniform(-0.5, 0.5), y_wall - 1.0])
        t.append(float(k if k < 10 else 100 + k))
    return pts, np.array(t), np.array(org)


def test_a_doubled_wall_scores_its_offset_not_the_cap() -> None:
    rng = np.random.default_rng(0)
    for offset in (0.12, 0.4, 0.75):
        pts, t, org = _wall_passes(offset, rng)
        got = leave_one_out_residual(pts, t, origins_xy=org, window_s=30.0, cell_m=0.05, cap_m=1.0)
        assert abs(got.mean_m - offset) < 0.05  # the wall offset to within a cell


def test_time_neighbours_cannot_vouch_for_each_other() -> None:
    rng = np.random.default_rng(3)
    pts, t, org = _wall_passes(0.4, rng)
    # leaving out only the scan itself, its own pass agrees with it: the window is what exposes the offset
    only_self = leave_one_out_residual(pts, None, origins_xy=org)
    windowed = leave_one_out_residual(pts, t, origins_xy=org, window_s=30.0)
    assert windowed.mean_m > 0.35  # the offset
    assert only_self.mean_m < 0.3 * windowed.mean_m


def _brute_force(
    points: list[np.ndarray], origins: np.ndarray, t: np.ndarray, window_s: float, cell: float, cap: float, mode: str
) -> np.ndarray:
    """Per scan, the counting map of the scans more than ``window_s`` away built from scratch (beams walked with
    the scalar DDA reference), its occupied cells in a KD-tree of their own, the capped nearest distance."""
    origin = (-50.0, -50.0)  # any grid origin on the cell lattice (a multiple of cell)

    def hit_cells(p: np.ndarray) -> set[tuple[int, int]]:
        return {(int(r), int(c)) for c, r in np.floor((p - origin) / cell).astype(int)}

    hits = [hit_cells(p) for p in points]
    frees = []
    for p, o, h in zip(points, origins, hits, strict=True):
        f = {rc for q in p for rc in traverse_segment_reference(tuple(o), tuple(q), origin, cell)}
        frees.append(f - h)
    out = np.full(len(points), np.nan)
    for i, p in enumerate(points):
        far = [j for j in range(len(points)) if abs(t[j] - t[i]) > window_s]
        n_hit: dict[tuple[int, int], int] = {}
        n_free: dict[tuple[int, int], int] = {}
        for j in far:
            for rc in hits[j]:
                n_hit[rc] = n_hit.get(rc, 0) + 1
            for rc in frees[j]:
                n_free[rc] = n_free.get(rc, 0) + 1
        occ = [rc for rc, k in n_hit.items() if k >= 2 and k > n_free.get(rc, 0)]
        if not occ:
            continue
        centres = (np.array([[c, r] for r, c in occ]) + 0.5) * cell + origin
        d, _ = cKDTree(centres).query(p, distance_upper_bound=cap)
        use = np.ones(len(p), dtype=bool)
        if mode == "observed":  # no wall within the cap counts only on a cell the other scans hit or saw through
            seen = set(n_hit) | set(n_free)
            rc = np.floor((p - origin) / cell).astype(int)
            use = np.isfinite(d) | np.array([(int(r), int(c)) in seen for c, r in rc])
        if np.isfinite(d).any():
            out[i] = float(np.mean(np.minimum(d[use], cap)))
    return out


def test_random_scenes_match_brute_force() -> None:
    rng = np.random.default_rng(1)
    pts, org = [], []
    for _ in range(30):
        centre = rng.normal(0, 0.3, 2)
        pts.append(rng.normal(0, 1.0, (int(rng.integers(20, 120)), 2)) + centre)
        org.append(centre + rng.normal(0, 0.5, 2))
    t = np.sort(rng.uniform(0, 120, 30))
    o = np.array(org)
    for mode in ("cap", "observed"):
        got = leave_one_out_residual(pts, t, origins_xy=o, window_s=30.0, cell_m=0.1, cap_m=0.5, unmatched=mode)
        want = _brute_force(pts, o, t, 30.0, 0.1, 0.5, mode)
        assert np.isfinite(want).sum() >= 10  # the scene exercises the comparison
        np.testing.assert_allclose(got.per_scan_m, want, atol=1e-9)


def test_observed_leaves_out_only_points_no_other_pass_saw() -> None:
    """unmatched="observed": a point with no wall within the cap counts (at the cap) where the other scans saw
    its cell (free), and is left out where they never did; "cap" counts both."""
    rng = np.random.default_rng(2)
    pts, t, org = _wall_passes(0.0, rng)
    extra_seen = np.array([[0.0, -0.5]])  # in front of the wall: every other scan looked through it
    extra_unseen = np.array([[0.0, 3.0]])  # 3 m behind the wall: nobody saw it
    pts[0] = np.vstack([pts[0], extra_seen, extra_unseen])
    cap = leave_one_out_residual(pts, t, origins_xy=org, window_s=30.0, cap_m=0.3, unmatched="cap")
    observed = leave_one_out_residual(pts, t, origins_xy=org, window_s=30.0, cap_m=0.3)  # the default
    n = len(pts[0])
    base = (cap.per_scan_m[0] * n - 2 * 0.3) / (n - 2)  # the wall points' mean
    assert observed.per_scan_m[0] == pytest.approx((base * (n - 2) + 0.3) / (n - 1), abs=1e-12)
    assert cap.per_scan_m[0] > observed.per_scan_m[0]


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="at least one scan"):
        leave_one_out_residual([])
    with pytest.raises(ValueError, match="non-decreasing"):
        leave_one_out_residual([np.zeros((1, 2)), np.zeros((1, 2))], np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="origins_xy must be 2 finite"):
        leave_one_out_residual([np.zeros((1, 2)), np.zeros((1, 2))], origins_xy=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="unmatched must be"):
        leave_one_out_residual([np.zeros((1, 2))], unmatched="ignore")
    with pytest.raises(ValueError, match="all finite"):
        leave_one_out_residual([np.array([[np.nan, 0.0]])])


def test_map_entropy_is_lower_for_a_crisp_map() -> None:
    from navgym.eval.consistency import mean_map_entropy

    true, _stamps = _loop()
    crisp = mean_map_entropy(np.vstack(_points(true, true)[::4]), stride=8)  # a subsample: same contrast, fast
    smeared = mean_map_entropy(np.vstack(_points(true, _over_read(true, 0.10))[::4]), stride=8)
    assert crisp < smeared - 0.3  # nats: drift smears the walls
    with pytest.raises(ValueError, match="radius_m > 0"):
        mean_map_entropy(np.zeros((10, 2)), radius_m=0.0)

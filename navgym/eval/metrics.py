"""SLAM accuracy metrics: trajectory error, filter consistency, landmark map and occupancy-map quality.

Pure numpy/scipy; every function takes plain arrays in the world ("map") frame, so the same code scores
the simulated runs (against ground truth) and synthetic tests. Chapter 7.3 of the design document asks
for the Absolute Trajectory Error (ATE) of SLAM against odometry; the rest quantify *why* it is good:
NEES/NIS consistency (the filter's covariance tells the truth) and map quality.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, stats
from scipy.optimize import linear_sum_assignment

from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import World

__all__ = [
    "RANK_TOL",
    "ATEResult",
    "LandmarkScore",
    "MapScore",
    "align_se2",
    "anees",
    "ate",
    "chi2_band",
    "final_drift",
    "landmark_score",
    "map_quality",
    "nees",
    "rpe",
    "true_occupancy",
]


def _as_traj(a: object, name: str, min_cols: int = 2) -> FloatArray:
    t = np.asarray(a, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] < min_cols or len(t) == 0:
        raise ValueError(f"{name} must be (N, >={min_cols}) with N >= 1, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite")
    return t


# ---------------------------------------------------------------------------------------- trajectories
def align_se2(est_xy: FloatArray, ref_xy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rigid (rotation + translation, no scale) least-squares alignment of ``est_xy`` onto ``ref_xy``.

    Umeyama/Kabsch: with centred point sets X (est) and Y (ref), the cross-covariance S = Y^T X / N has
    SVD U D V^T and the optimal rotation is R = U diag(1, det(U V^T)) V^T; t = mean(ref) - R mean(est).
    Returns (R (2, 2), t (2,)) such that ``est_xy @ R.T + t`` is closest to ``ref_xy``.
    """
    x = _as_traj(est_xy, "est_xy")[:, :2]
    y = _as_traj(ref_xy, "ref_xy")[:, :2]
    if x.shape != y.shape:
        raise ValueError(f"est_xy and ref_xy must have the same shape, got {x.shape} and {y.shape}")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    s = (y - my).T @ (x - mx) / len(x)  # cross-covariance
    u, _, vt = np.linalg.svd(s)
    sign = np.sign(np.linalg.det(u @ vt)) or 1.0  # no reflections
    rot = u @ np.diag([1.0, sign]) @ vt
    return rot, my - rot @ mx


@dataclass(frozen=True, slots=True)
class ATEResult:
    """Absolute trajectory error of positions [m]: RMSE, mean, median and max of the per-pose errors."""

    rmse_m: float
    mean_m: float
    median_m: float
    max_m: float
    errors_m: FloatArray  # (N,) per-pose position error


def ate(est: FloatArray, ref: FloatArray, *, align: bool = True) -> ATEResult:
    """ATE of the positions of ``est`` (N, >=2) against ``ref`` (N, >=2) at the same timestamps.

    ``align=True`` first applies the SE(2) Umeyama alignment (the usual definition, as in ``evo``);
    ``align=False`` compares directly, which is meaningful here because the filter starts at the known
    start pose in the shared world frame.
    """
    e = _as_traj(est, "est")[:, :2]
    r = _as_traj(ref, "ref")[:, :2]
    if e.shape != r.shape:
        raise ValueError(f"est and ref must have the same length, got {len(e)} and {len(r)}")
    if align and len(e) >= 2:
        rot, t = align_se2(e, r)
        e = e @ rot.T + t
    err = np.linalg.norm(e - r, axis=1)
    return ATEResult(
        rmse_m=float(np.sqrt(np.mean(err**2))),
        mean_m=float(np.mean(err)),
        median_m=float(np.median(err)),
        max_m=float(np.max(err)),
        errors_m=err,
    )


def _relative(p: FloatArray, q: FloatArray) -> FloatArray:
    """Pose q expressed in the frame of pose p, row-wise: p^-1 (+) q."""
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    dx, dy = q[:, 0] - p[:, 0], q[:, 1] - p[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(q[:, 2] - p[:, 2])], axis=1)


def rpe(est: FloatArray, ref: FloatArray, *, delta: int = 1) -> tuple[float, float]:
    """Relative pose error over ``delta`` steps: (translational RMSE [m], rotational RMSE [rad]).

    For each i, E_i = (ref_i^-1 ref_{i+delta})^-1 (est_i^-1 est_{i+delta}); independent of any global
    alignment, it measures local drift.
    """
    e = _as_traj(est, "est", 3)
    r = _as_traj(ref, "ref", 3)
    if e.shape[0] != r.shape[0]:
        raise ValueError(f"est and ref must have the same length, got {len(e)} and {len(r)}")
    if not isinstance(delta, int | np.integer) or delta < 1:
        raise ValueError(f"delta must be an integer >= 1, got {delta!r}")
    if len(e) <= delta:
        return float("nan"), float("nan")
    de = _relative(e[:-delta], e[delta:])
    dr = _relative(r[:-delta], r[delta:])
    err = _relative(dr, de)  # dr^-1 (+) de
    return float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1)))), float(np.sqrt(np.mean(err[:, 2] ** 2)))


def final_drift(est: FloatArray, ref: FloatArray) -> tuple[float, float]:
    """(final position error [m], same as a percentage of the reference path length)."""
    e = _as_traj(est, "est")
    r = _as_traj(ref, "ref")
    if len(e) != len(r):
        raise ValueError(f"est and ref must have the same length, got {len(e)} and {len(r)}")
    d = float(np.linalg.norm(e[-1, :2] - r[-1, :2]))
    length = float(np.sum(np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1)))
    return d, (100.0 * d / length if length > 0 else float("nan"))


# ---------------------------------------------------------------------------------------- consistency
RANK_TOL = 1e-9  # a covariance with eigenvalues below RANK_TOL * the largest is treated as singular


def nees(err: FloatArray, cov: FloatArray, *, angle_index: int | None = 2) -> FloatArray:
    """Normalised estimation error squared e^T P^-1 e, row-wise for err (N, n) and cov (N, n, n).

    The component ``angle_index`` of the error is wrapped to (-pi, pi] first (None: no angle). Rows whose
    covariance is singular or numerically rank-deficient (smallest eigenvalue <= ``RANK_TOL`` x largest)
    give NaN: the NEES is undefined there. This happens right after the known start (zero covariance,
    then one rank-2 wheel-noise step) and would otherwise report 1e16 for a 0.1 mm modelling error.
    """
    e = np.atleast_2d(np.asarray(err, dtype=np.float64)).copy()
    p = np.asarray(cov, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    n = e.shape[1]
    if p.shape != (len(e), n, n):
        raise ValueError(f"cov must be (N, {n}, {n}) matching err (N={len(e)}), got {p.shape}")
    if angle_index is not None:
        if not 0 <= angle_index < n:
            raise ValueError(f"angle_index must be in [0, {n}) or None, got {angle_index}")
        e[:, angle_index] = wrap_angle(e[:, angle_index])
    vals, vecs = np.linalg.eigh(0.5 * (p + np.swapaxes(p, 1, 2)))
    ok = (vals[:, -1] > 0) & (vals[:, 0] > RANK_TOL * vals[:, -1])
    proj = np.einsum("nij,ni->nj", vecs, e)  # e in the eigenbasis
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sum(proj**2 / vals, axis=1)
    return np.where(ok, out, np.nan)


def chi2_band(dof: int, n_samples: int, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided ``prob`` band of the mean of ``n_samples`` independent chi-square(dof) variables.

    n_samples * mean ~ chi2(n_samples * dof), so the band is chi2.ppf((1 -+ prob) / 2, N dof) / N.
    For Monte-Carlo ANEES (Bar-Shalom) ``n_samples`` is the number of independent runs.
    """
    if dof < 1 or n_samples < 1:
        raise ValueError(f"dof and n_samples must be >= 1, got {dof}, {n_samples}")
    if not 0.0 < prob < 1.0:
        raise ValueError(f"prob must be in (0, 1), got {prob}")
    k = n_samples * dof
    lo = stats.chi2.ppf((1.0 - prob) / 2.0, k) / n_samples
    hi = stats.chi2.ppf((1.0 + prob) / 2.0, k) / n_samples
    return float(lo), float(hi)


def anees(nees_values: FloatArray) -> float:
    """Average NEES (or NIS) over all finite entries; NaN if there are none."""
    v = np.asarray(nees_values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    return float(np.mean(v)) if len(v) else float("nan")


# ---------------------------------------------------------------------------------------- landmarks
@dataclass(frozen=True, slots=True)
class LandmarkScore:
    """Estimated landmarks against the true ones after an optimal one-to-one assignment.

    ``matched``: true landmarks with an estimate within ``match_radius_m``; ``rmse_m`` over those pairs;
    ``missed`` = true - matched; ``duplicates``: unassigned estimates within the radius of a true
    landmark that already has its estimate; ``spurious``: estimates far from every true landmark.
    """

    rmse_m: float
    matched: int
    missed: int
    duplicates: int
    spurious: int
    pairs: NDArray[np.int64]  # (K, 2) of (estimate index, true index)


def landmark_score(est_xy: FloatArray, true_xy: FloatArray, *, match_radius_m: float = 0.5) -> LandmarkScore:
    """Score ``est_xy`` (N, 2) against ``true_xy`` (M, 2) by the Hungarian assignment of distances."""
    if not match_radius_m > 0:
        raise ValueError(f"match_radius_m must be > 0, got {match_radius_m}")
    e = np.asarray(est_xy, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(true_xy, dtype=np.float64).reshape(-1, 2)
    if len(e) == 0 or len(t) == 0:
        return LandmarkScore(float("nan"), 0, len(t), 0, len(e), np.zeros((0, 2), dtype=np.int64))
    d = np.linalg.norm(e[:, None, :] - t[None, :, :], axis=2)  # (N, M)
    # pairs beyond the radius cost more than any in-radius pair, so they are used only when forced
    big = 1e6
    rows, cols = linear_sum_assignment(np.where(d <= match_radius_m, d, big))
    ok = d[rows, cols] <= match_radius_m
    rows, cols = rows[ok], cols[ok]
    unassigned = np.setdiff1d(np.arange(len(e)), rows)
    near = d[unassigned].min(axis=1) <= match_radius_m if len(unassigned) else np.zeros(0, dtype=bool)
    rmse = float(np.sqrt(np.mean(d[rows, cols] ** 2))) if len(rows) else float("nan")
    return LandmarkScore(
        rmse_m=rmse,
        matched=len(rows),
        missed=len(t) - len(rows),
        duplicates=int(np.sum(near)),
        spurious=int(np.sum(~near)),
        pairs=np.stack([rows, cols], axis=1).astype(np.int64),
    )


# ---------------------------------------------------------------------------------------- maps
def true_occupancy(
    world: World, resolution_m: float, origin_xy: tuple[float, float], shape: tuple[int, int], *, supersample: int = 4
) -> NDArray[np.bool_]:
    """Ground-truth occupancy of grid cells: a cell is occupied if any part of it holds an obstacle.

    Sampled at ``supersample`` x ``supersample`` points per cell (``World.raster`` at the finer resolution),
    because a lidar endpoint on an obstacle's surface lands in a cell that the surface only partly covers.
    """
    if supersample < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    h, w = shape
    fine, _ = world.raster(resolution_m / supersample, origin_xy=origin_xy, shape=(h * supersample, w * supersample))
    return np.asarray(fine.reshape(h, supersample, w, supersample).any(axis=(1, 3)))


@dataclass(frozen=True, slots=True)
class MapScore:
    """Occupancy-map quality against the world on the observable region (see :func:`map_quality`)."""

    iou_occupied: float
    precision_occupied: float
    recall_occupied: float
    iou_free: float
    precision_free: float
    recall_free: float
    coverage_free: float  # fraction of the reachable free cells that the map has observed


def _ratio(a: int, b: int) -> float:
    return float(a) / float(b) if b > 0 else float("nan")


def map_quality(
    grid: OccupancyGrid,
    world: World,
    start_xy: tuple[float, float],
    *,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.25,
    truth: NDArray[np.bool_] | None = None,
) -> MapScore:
    """IoU, precision and recall of the occupied and the free cells of an ``OccupancyGrid``.

    The scored region is what a robot starting at ``start_xy`` can observe: the connected free space
    that contains the start (cells holding no obstacle) and the obstacle-surface cells that border it
    (8-neighbourhood). A cell is predicted occupied if P > ``occupied_thresh`` and free if it was observed
    with P < ``free_thresh`` (the map_server thresholds). Occupied: precision counts a prediction as right
    if the cell truly holds an obstacle; recall and IoU are against the surface cells (cells deeper
    inside obstacles are never visible and are left out of both sets). Free: against the reachable free
    space (precision: the predicted-free cell holds no obstacle). ``truth`` may pass a precomputed
    :func:`true_occupancy` of the grid's cells.
    """
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise ValueError(f"need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh}, {occupied_thresh}")
    shape = grid.shape
    occ_true = truth if truth is not None else true_occupancy(world, grid.resolution_m, grid.origin_xy, shape)
    if occ_true.shape != shape:
        raise ValueError(f"truth must have the grid's shape {shape}, got {occ_true.shape}")
    labels, _ = ndimage.label(~occ_true)
    rc = grid.world_to_cell(np.asarray(start_xy, dtype=np.float64)[:2])
    if not bool(grid.in_bounds(rc)) or occ_true[rc[0], rc[1]]:
        raise ValueError(f"start_xy {tuple(start_xy)} must lie in the grid's free space")
    free_true = labels == labels[rc[0], rc[1]]
    surface = occ_true & ndimage.binary_dilation(free_true, structure=np.ones((3, 3), dtype=bool))
    region = free_true | surface

    p = grid.probability()
    observed = grid.observed
    occ_pred = observed & (p > occupied_thresh)
    free_pred = observed & (p < free_thresh)

    occ_in = occ_pred & region
    tp_occ = int(np.sum(occ_in & surface))
    iou_occ = _ratio(tp_occ, int(np.sum(occ_in | surface)))
    prec_occ = _ratio(int(np.sum(occ_pred & occ_true)), int(np.sum(occ_pred)))
    rec_occ = _ratio(tp_occ, int(np.sum(surface)))

    free_in = free_pred & region
    tp_free = int(np.sum(free_in & free_true))
    return MapScore(
        iou_occupied=iou_occ,
        precision_occupied=prec_occ,
        recall_occupied=rec_occ,
        iou_free=_ratio(tp_free, int(np.sum(free_in | free_true))),
        precision_free=_ratio(int(np.sum(free_pred & ~occ_true)), int(np.sum(free_pred))),
        recall_free=_ratio(tp_free, int(np.sum(free_true))),
        coverage_free=_ratio(int(np.sum(observed & free_true)), int(np.sum(free_true))),
    )

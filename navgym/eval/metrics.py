"""SLAM accuracy metrics: trajectory error, filter consistency, landmark map and occupancy-map quality.

Pure numpy/scipy; the trajectory and consistency statistics (ATE, NEES, chi-square bands) are those of
:mod:`navgym.slam.stats`, re-exported here. Every function takes plain arrays in the world ("map")
frame, so the same code scores the simulated runs (against ground truth) and synthetic tests. Chapter
7.3 of the design document asks for the Absolute Trajectory Error (ATE) of SLAM against odometry; the
rest quantify *why* it is good: NEES/NIS consistency (the filter's covariance tells the truth) and map quality.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.optimize import linear_sum_assignment

from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.grid import OccupancyGrid

# NEES, chi-square bands, ATE and the rank tolerance live once, in navgym.slam.stats; re-exported for callers
from navgym.slam.stats import RANK_TOL, ATEResult, align_se2, anees, as_trajectory, ate, chi2_band, nees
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


# ---------------------------------------------------------------------------------------- trajectories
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
    e = as_trajectory(est, "est", 3)
    r = as_trajectory(ref, "ref", 3)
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
    e = as_trajectory(est, "est")
    r = as_trajectory(ref, "ref")
    if len(e) != len(r):
        raise ValueError(f"est and ref must have the same length, got {len(e)} and {len(r)}")
    d = float(np.linalg.norm(e[-1, :2] - r[-1, :2]))
    length = float(np.sum(np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1)))
    return d, (100.0 * d / length if length > 0 else float("nan"))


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

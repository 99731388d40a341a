"""Correlative scan-to-map matching against the occupancy grid (Olson 2009 style), with a covariance.

Sensor model: each scan end point p_i (robot frame) seen from pose x lands at T(x) p_i in the map (eq. 4.7),
and its distance d_i to the nearest occupied cell centre is N(0, sigma^2) for a hit on the mapped surface,
with a floor w for anything else (clutter, dynamic objects, map error):

    s_i(x) = log((1 - w) exp(-d_i^2 / (2 sigma^2)) + w),      S(x) = sum_i s_i(x)   (log-likelihood)

On a cell never observed (unknown) the floor is log(u) with u > w: an end point in unknown space is
weaker evidence against the pose than one in space the map knows is free, and is never scored as free.

Search (``match_scan``): (1) a coarse lattice over a window around the prior pose, translations in whole
cells and rotations of one cell at the typical point range, scored by nearest-cell lookups of s with
sigma blurred to at least one cell (Olson's smoothed lookup table); (2) Levenberg-Marquardt on S from the
best lattice pose, d^2 read by cubic convolution so S is smooth, steps kept within one lattice step (first
on the blurred model when sigma is well below a cell); (3) the covariance of the pose from the score
distribution: its curvature at the peak (the Gaussian fit to exp(S), Laplace), each principal information
floored at a uniform distribution over the window (a direction the scan does not constrain, such as along
a corridor, gets the window's variance), plus Olson's second moment of the lattice distribution exp(S_k)
about the match over the lattice poses more than one step away from the best (a second mode or a flat
valley the curvature cannot see). ``MatchResult.ok`` says whether to trust it.

Use (a pose measurement for :func:`navgym.slam.pose_update.pose_update_inplace`)::

    mmap = MatchMap(grid)                                   # rebuild when the grid has changed enough
    pts, ok = deskew_points(ranges, valid, beam_times(stamp), stamps, odom_poses, t_frame)
    res = match_scan(mmap, pts[ok], prior_pose)             # match before adding this scan to the grid
    if res.ok:
        pose_update_inplace(x, P, res.pose, res.cov, gate_d2=chi2.ppf(0.999, 3))

The measurement is relative to the map, which was built from earlier estimates: its covariance says how
well the scan fits the map, not how well the map fits the world.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from navgym.constants import LIDAR_MAX_RANGE_M, LIDAR_MIN_RANGE_M, SCAN_OFFSET_X_M
from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.grid import OccupancyGrid
from navgym.slam.hit_means import HitMeans
from navgym.slam.scan_kernels import coarse_scores_nb, fine_eval_nb, refine_nb

_TOL_M = 1e-5  # refinement stops when a step is below these
_TOL_RAD = 1e-5

__all__ = ["HitMeans", "MatchMap", "MatchResult", "ScanMatchConfig", "match_scan", "scan_points"]


@dataclass(frozen=True, slots=True)
class ScanMatchConfig:
    """Scan-matcher settings (units in the names).

    ``sigma_m``: std of an end point's distance to the mapped surface (range noise, map discretisation
    and surface roughness together); the covariance scales with it, so it must be honest. Independent
    errors would give sqrt(0.01^2 + (0.05 / sqrt(12))^2) = 0.018 m for the LDS-01 on a 5 cm grid, but
    neighbouring beams hit the same cells and a wall is stored at cell centres (a match on a 5 cm grid is
    biased by up to ~1.5 cm where few walls are in view), so the errors are correlated. The default, one
    cell (0.05 m), gives a mean pose NEES of 1.9 (3 expected) on turtlebot3_world and about 4 with its
    pillars removed (walls only); 0.025 m gave 7.3 and 8-12 (benchmarks/bench_scan_match.py prints both).
    ``outlier_prob``: likelihood floor w in known space;
    ``unknown_prob``: floor u on unknown cells (w < u < 1). ``occupied_min_logodds``: a cell is occupied
    when observed and l > this. ``max_distance_m``: the distance field's cap. ``window_xy_m``/
    ``window_theta_rad``: half-widths of the coarse search around the prior (cover the prior's 3 sigma;
    the cost grows with their product). ``coarse_max_points``: the lattice scores at most this many evenly
    spaced points (the refinement and the covariance use all). ``max_iterations``: per refinement stage.
    ``min_points``/``min_inlier_fraction``/``min_known_fraction``: a match with fewer
    points, inliers (d < 3 sigma) or points on observed cells is not ``ok``.
    """

    sigma_m: float = 0.05
    outlier_prob: float = 0.02
    unknown_prob: float = 0.1
    occupied_min_logodds: float = 0.0
    max_distance_m: float = 0.5
    window_xy_m: float = 0.15
    window_theta_rad: float = math.radians(5.0)
    max_iterations: int = 20
    coarse_max_points: int = 180
    min_points: int = 30
    min_inlier_fraction: float = 0.4
    min_known_fraction: float = 0.3

    def __post_init__(self) -> None:
        for name in ("sigma_m", "max_distance_m", "window_xy_m", "window_theta_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not 0.0 < self.outlier_prob < self.unknown_prob < 1.0:
            raise ValueError(f"need 0 < outlier_prob < unknown_prob < 1, got {self.outlier_prob}, {self.unknown_prob}")
        if self.window_theta_rad >= math.pi:
            raise ValueError(f"window_theta_rad must be < pi, got {self.window_theta_rad}")
        if self.max_iterations < 1 or self.min_points < 1:
            raise ValueError(
                f"need max_iterations >= 1 and min_points >= 1, got {self.max_iterations}, {self.min_points}"
            )
        for name in ("min_inlier_fraction", "min_known_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        if not math.isfinite(self.occupied_min_logodds):
            raise ValueError(f"occupied_min_logodds must be finite, got {self.occupied_min_logodds}")


class MatchMap:
    """The lookup tables of one grid snapshot: squared distance to the nearest occupied cell (its centre,
    or with ``hits`` the mean of the end points that fell in it, see :class:`HitMeans`; capped at
    ``max_distance_m``), the coarse per-cell score, and the observed mask. Rebuild when the grid changes
    enough to matter (the distance transform is the expensive part, see benchmarks/bench_scan_match.py)."""

    def __init__(
        self, grid: OccupancyGrid, config: ScanMatchConfig | None = None, hits: HitMeans | None = None
    ) -> None:
        if hits is not None and not hits.fits(grid):
            raise ValueError("hits must be the HitMeans of this grid (same shape, origin and resolution)")
        self.config = cfg = config or ScanMatchConfig()
        self.resolution_m = float(grid.resolution_m)
        self.origin_xy = (float(grid.origin_xy[0]), float(grid.origin_xy[1]))
        lo = np.asarray(grid.log_odds, dtype=np.float64)
        self.known: NDArray[np.bool_] = np.ascontiguousarray(grid.observed & np.isfinite(lo))
        occupied = self.known & (lo > cfg.occupied_min_logodds)  # NaN compares False: never occupied
        self.n_occupied = int(occupied.sum())
        cap = cfg.max_distance_m
        self.log_outlier = math.log(cfg.outlier_prob)
        self.log_unknown = math.log(cfg.unknown_prob)
        # Olson's smoothed table for the lattice: sigma blurred to at least one cell, so the lattice cannot
        # step over the peak; unknown cells floored at log(u). Far from every occupied cell (d = cap) it is
        # one constant per known/unknown, so only the observed part (+ the cap) is computed.
        sc = max(cfg.sigma_m, self.resolution_m)

        def coarse_of(d2: FloatArray, known: NDArray[np.bool_]) -> FloatArray:
            c = np.log((1.0 - cfg.outlier_prob) * np.exp(-d2 / (2.0 * sc * sc)) + cfg.outlier_prob)
            return np.where(known, c, np.maximum(c, self.log_unknown))

        self.d2: FloatArray = np.full(lo.shape, cap * cap)
        far = coarse_of(np.full((1, 2), cap * cap), np.array([[True, False]]))[0]  # (known, unknown) at d = cap
        self.coarse: FloatArray = np.where(self.known, far[0], far[1])
        if self.n_occupied:
            rows, cols = np.flatnonzero(occupied.any(axis=1)), np.flatnonzero(occupied.any(axis=0))
            m = math.ceil(cap / self.resolution_m) + 2
            r0, r1 = max(rows[0] - m, 0), min(rows[-1] + m + 1, lo.shape[0])
            c0, c1 = max(cols[0] - m, 0), min(cols[-1] + m + 1, lo.shape[1])
            if hits is None:
                d = np.minimum(ndimage.distance_transform_edt(~occupied[r0:r1, c0:c1]) * self.resolution_m, cap)
                d2 = d * d
            else:
                d2 = np.minimum(self._d2_to_hits(occupied[r0:r1, c0:c1], hits, r0, c0), cap * cap)
            self.d2[r0:r1, c0:c1] = d2
            self.coarse[r0:r1, c0:c1] = coarse_of(d2, self.known[r0:r1, c0:c1])

    def _d2_to_hits(self, occupied: NDArray[np.bool_], hits: HitMeans, r0: int, c0: int) -> FloatArray:
        """Squared distance from each cell centre of the window (offset r0, c0) to the mean end point of
        its nearest occupied cell (that cell's centre where no end point was counted); cells farther than
        the cap plus one cell from every occupied centre get the distance to the centre (the caller caps)."""
        res = self.resolution_m
        d, (ir, ic) = ndimage.distance_transform_edt(~occupied, return_indices=True)
        out = (d * res) ** 2
        near = np.nonzero(d * res <= self.config.max_distance_m + res)  # only these can fall below the cap
        rr, cc = ir[near] + r0, ic[near] + c0
        n = hits.count[rr, cc]
        has = n > 0
        safe = np.where(has, n, 1.0)
        mx = np.where(has, hits.sum_xy[rr, cc, 0] / safe, self.origin_xy[0] + (cc + 0.5) * res)
        my = np.where(has, hits.sum_xy[rr, cc, 1] / safe, self.origin_xy[1] + (rr + 0.5) * res)
        cy = self.origin_xy[1] + (near[0] + r0 + 0.5) * res
        cx = self.origin_xy[0] + (near[1] + c0 + 0.5) * res
        out[near] = (cx - mx) ** 2 + (cy - my) ** 2
        return out

    def point_scores(self, points_world: FloatArray) -> FloatArray:
        """Per-point log-likelihood s_i (N,) of map-frame points (the score ``match_scan`` maximises)."""
        p = np.ascontiguousarray(np.asarray(points_world, dtype=np.float64).reshape(-1, 2))
        out = np.empty(p.shape[0])
        self._eval(p, np.zeros(3), out)
        return out

    def _eval(
        self, pts: FloatArray, pose: FloatArray, out: FloatArray
    ) -> tuple[float, FloatArray, FloatArray, int, int]:
        cfg = self.config
        return fine_eval_nb(
            self.d2,
            self.known,
            self.origin_xy[0],
            self.origin_xy[1],
            self.resolution_m,
            pts,
            np.ascontiguousarray(pose, dtype=np.float64),
            1.0 / (2.0 * cfg.sigma_m**2),
            cfg.outlier_prob,
            self.log_unknown,
            (3.0 * cfg.sigma_m) ** 2,
            out,
        )


@dataclass(frozen=True, slots=True)
class MatchResult:
    """Outcome of :func:`match_scan`.

    ``pose`` (3,) the matched robot pose in the map frame, ``cov`` (3, 3) its covariance (the R of a
    full-pose measurement); ``ok`` whether the match passed the quality checks, ``reason`` why not;
    ``score`` mean log-likelihood per point; ``inlier_fraction`` points within 3 sigma of the map;
    ``known_fraction`` points on observed cells; ``n_points`` points used; ``iterations`` of the refinement.
    """

    pose: FloatArray
    cov: FloatArray
    ok: bool
    reason: str
    score: float
    inlier_fraction: float
    known_fraction: float
    n_points: int
    iterations: int


def scan_points(
    ranges_m: FloatArray,
    valid: NDArray[np.bool_],
    angles_rad: FloatArray | None = None,
    *,
    sensor_offset_xy: tuple[float, float] = (SCAN_OFFSET_X_M, 0.0),
    min_range_m: float = LIDAR_MIN_RANGE_M,
    max_range_m: float = LIDAR_MAX_RANGE_M,
) -> FloatArray:
    """End points (M, 2) in the robot (base_footprint) frame of the returned beams within [min, max] range;
    default angles: beam i at i 2 pi / N."""
    r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
    v = np.asarray(valid)
    if v.shape != r.shape or v.dtype != np.bool_:
        raise ValueError(f"valid must be a bool array shaped like ranges {r.shape}, got {v.dtype} {v.shape}")
    a = np.arange(r.size) * (2.0 * math.pi / r.size) if angles_rad is None else np.asarray(angles_rad, np.float64)
    if a.shape != r.shape:
        raise ValueError(f"angles_rad must have one angle per beam ({r.size}), got shape {a.shape}")
    with np.errstate(invalid="ignore"):
        keep = v & np.isfinite(r) & (r >= min_range_m) & (r <= max_range_m)
    return np.stack(
        [r[keep] * np.cos(a[keep]) + sensor_offset_xy[0], r[keep] * np.sin(a[keep]) + sensor_offset_xy[1]], 1
    )


def _failed(prior: FloatArray, reason: str, n: int) -> MatchResult:
    return MatchResult(prior.copy(), np.diag([np.inf] * 3), False, reason, -np.inf, 0.0, 0.0, n, 0)


def match_scan(
    mmap: MatchMap,
    points: FloatArray,
    prior_pose: FloatArray,
    *,
    window_xy_m: float | None = None,
    window_theta_rad: float | None = None,
) -> MatchResult:
    """Match robot-frame end points (N, 2) (e.g. de-skewed, :func:`navgym.slam.deskew.deskew_points`) to the
    map around ``prior_pose`` (x, y, theta); see the module docstring for the three stages.

    ``window_xy_m`` / ``window_theta_rad`` override the config's search half-widths for this call (e.g. a
    wide window to re-localise after a blackout; the lattice cost grows with their product).
    """
    cfg = mmap.config
    if window_xy_m is not None or window_theta_rad is not None:
        cfg = dataclasses.replace(
            cfg,
            window_xy_m=cfg.window_xy_m if window_xy_m is None else window_xy_m,
            window_theta_rad=cfg.window_theta_rad if window_theta_rad is None else window_theta_rad,
        )  # validated by ScanMatchConfig
    prior = np.asarray(prior_pose, dtype=np.float64).reshape(-1)
    if prior.shape != (3,) or not np.all(np.isfinite(prior)):
        raise ValueError(f"prior_pose must be a finite (x, y, theta), got {prior_pose!r}")
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must be an (N, 2) array, got shape {pts.shape}")
    pts = np.ascontiguousarray(pts[np.all(np.isfinite(pts), axis=1)])
    n = pts.shape[0]
    if n < cfg.min_points:
        return _failed(prior, f"{n} points < min_points = {cfg.min_points}", n)
    if mmap.n_occupied == 0:
        return _failed(prior, "the map has no occupied cells", n)
    res = mmap.resolution_m
    # (1) coarse lattice: whole-cell shifts; rotation step moves a point at the 90th-percentile range by a cell
    k = math.ceil(cfg.window_xy_m / res - 1e-9)
    shifts = np.arange(-k, k + 1, dtype=np.int64)
    r_pts = np.sort(np.hypot(pts[:, 0], pts[:, 1]))
    r_ref = max(float(r_pts[int(0.9 * (n - 1))]), res)
    th_step = min(res / r_ref, cfg.window_theta_rad)
    m = math.ceil(cfg.window_theta_rad / th_step - 1e-9)
    dths: FloatArray = np.arange(-m, m + 1, dtype=np.float64) * (cfg.window_theta_rad / m)
    stride = max(1, -(-n // cfg.coarse_max_points))  # every stride-th point for the lattice only
    scores = coarse_scores_nb(
        mmap.coarse, mmap.log_unknown, mmap.origin_xy[0], mmap.origin_xy[1], res, pts[::stride], prior, shifts, dths
    )
    a, ix, iy = (int(v) for v in np.unravel_index(int(np.argmax(scores)), scores.shape))
    x = prior + np.array([shifts[ix] * res, shifts[iy] * res, dths[a]])
    # (2) Levenberg-Marquardt on S from the best lattice pose, first on the blurred model (a basin as wide as
    # the lattice step), then on the sensor model; steps kept within one lattice step
    sc = max(cfg.sigma_m, res)
    it_total = 0
    for sigma in (sc, cfg.sigma_m) if sc > 1.5 * cfg.sigma_m else (cfg.sigma_m,):
        x, total, hess, n_in, n_known, it = refine_nb(
            mmap.d2,
            mmap.known,
            mmap.origin_xy[0],
            mmap.origin_xy[1],
            res,
            pts,
            x,
            1.0 / (2.0 * sigma**2),
            cfg.outlier_prob,
            mmap.log_unknown,
            (3.0 * cfg.sigma_m) ** 2,
            cfg.max_iterations,
            _TOL_M,
            _TOL_RAD,
            res,
            th_step,
        )
        it_total += it
    x[2] = wrap_angle(x[2])
    # (3) covariance: curvature of S at the peak, information floored at a uniform window, plus the
    # lattice distribution's mass away from the peak (Olson 2009's moment estimate)
    scale = np.array([cfg.window_xy_m, cfg.window_xy_m, cfg.window_theta_rad]) / math.sqrt(3.0)
    info = -0.5 * (hess + hess.T) * np.outer(scale, scale)  # information in window units
    ev, vec = np.linalg.eigh(info)
    cov_local = (vec / np.maximum(ev, 1.0)) @ vec.T * np.outer(scale, scale)
    cov = cov_local + _lattice_moment(scores, shifts, dths, res, prior, x, (a, ix, iy))
    cov = 0.5 * (cov + cov.T)
    inlier_fraction, known_fraction = n_in / n, n_known / n
    reason = ""
    if not np.all(np.isfinite(cov)) or not np.all(np.isfinite(x)):
        reason = "non-finite result"
    elif inlier_fraction < cfg.min_inlier_fraction:
        reason = f"inlier fraction {inlier_fraction:.2f} < {cfg.min_inlier_fraction}"
    elif known_fraction < cfg.min_known_fraction:
        reason = f"known fraction {known_fraction:.2f} < {cfg.min_known_fraction}"
    elif (
        bool(np.any(np.abs(x - prior)[:2] > cfg.window_xy_m + res))
        or abs(float(wrap_angle(x[2] - prior[2]))) > 1.5 * cfg.window_theta_rad
    ):
        reason = "the refinement left the search window"
    return MatchResult(x, cov, not reason, reason, total / n, inlier_fraction, known_fraction, n, it_total)


def _lattice_moment(
    scores: FloatArray,
    shifts: NDArray[np.int64],
    dths: FloatArray,
    res: float,
    prior: FloatArray,
    x: FloatArray,
    best: tuple[int, int, int],
) -> FloatArray:
    """sum_k p_k (x_k - x)(x_k - x)^T over the lattice poses more than one step from the best, p_k = exp(S_k)
    normalised over the whole lattice (Olson 2009's covariance estimate, restricted to the far lattice)."""
    p = np.exp(scores - scores.max())
    total = float(p.sum())
    a, ix, iy = best
    near = p[max(a - 1, 0) : a + 2, max(ix - 1, 0) : ix + 2, max(iy - 1, 0) : iy + 2]
    if total - float(near.sum()) <= 1e-9 * total:  # a single peak (the usual case): nothing far away
        return np.zeros((3, 3))
    far = np.ones(p.shape, dtype=bool)
    far[max(a - 1, 0) : a + 2, max(ix - 1, 0) : ix + 2, max(iy - 1, 0) : iy + 2] = False
    ka, kx, ky = np.nonzero(far & (p > 1e-12))
    wk = p[ka, kx, ky] / total
    d = np.stack(
        [
            prior[0] + shifts[kx] * res - x[0],
            prior[1] + shifts[ky] * res - x[1],
            wrap_angle(prior[2] + dths[ka] - x[2]),
        ],
        axis=1,
    )
    return (d * wk[:, None]).T @ d

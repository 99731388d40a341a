"""Cylinder landmarks from a 2D scan (design document section 4.2, "Feature Extraction").

Pipeline: scan (ranges + validity) -> Cartesian points in the scan frame -> clusters of consecutive
points (with the 360-degree wrap-around merge) -> circle fit per cluster (eq. 4.2, centroid-shifted
algebraic least squares solved with SVD) -> filters -> :class:`~navgym.slam.types.Detection` in the
robot frame with a covariance from the fit. A cluster is kept only if (in order): both its ends are
depth discontinuities (silhouette: a wall piece split off by noise is not), it is no wider than a
pillar, the free fit's radius is within ``radius_tolerance_m`` of ``expected_radius_m`` with RMS
residual <= ``max_residual_m`` (corners fit badly; a straight cluster fits a huge circle), the centre
lies farther from the sensor than the points (near side; rejects concave corners), the mean
inscribed angle is below ``max_inscribed_angle_rad`` (straightness), the known-radius fit's residuals
pass a chi-square test against the range noise, and that circle beats the best straight line by
``min_line_chi2`` sigma^2 (distant wall pieces seen through gaps).

Conventions (decided here, tested in ``tests/slam/test_landmarks.py``):

- A point exists for beam i iff ``valid[i]`` and its range is in (0, max_range_m]. NaN, inf, 0,
  negative and too-long ranges are simply not points (never an error): garbage yields no detection.
- Clustering runs over the valid points in beam order. Two consecutive points join one cluster if
  their Euclidean distance is below ``cluster_threshold_m + cluster_threshold_per_m * r`` (r the
  nearer range: beam spacing and noise grow with range) AND at most ``max_gap_beams`` invalid
  beams lie between them (default 1: a single dropped beam inside a pillar does not split it; two
  do). ``max_gap_beams=0`` makes every invalid beam a break.
- The scan is treated as closed (beam 0 follows beam B-1) when the angles span the full circle; the
  last and first clusters are then merged under the same rule.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from navgym.constants import LANDMARK_RADIUS_M, LIDAR_BEAMS, LIDAR_MAX_RANGE_M, SCAN_OFFSET_X_M
from navgym.slam.types import Detection, FloatArray

logger = logging.getLogger(__name__)

__all__ = [
    "CircleFit",
    "LandmarkConfig",
    "extract_landmarks",
    "fit_circle",
    "fit_circle_known_radius",
    "scan_points",
    "validate_scan",
]


@dataclass(frozen=True, slots=True)
class LandmarkConfig:
    """Clustering, fitting and acceptance parameters.

    ``range_noise_std_m`` / ``range_noise_frac``: per-point 1-sigma range noise
    sigma(r) = max(range_noise_std_m, range_noise_frac * r) (the LDS-01 precision, 3.5 % / 3 above
    0.5 m), used for the detection covariance. ``range_floor_m`` / ``bearing_floor_rad`` are added
    (in quadrature) to R so that it never collapses for clusters with many points.
    ``refine_with_expected_radius``: after the algebraic fit has passed the filters, re-estimate the
    centre by Gauss-Newton on the geometric distance with the radius fixed to ``expected_radius_m``
    (much better conditioned on short arcs; the free fit still decides acceptance).
    """

    max_range_m: float = LIDAR_MAX_RANGE_M
    cluster_threshold_m: float = 0.10
    cluster_threshold_per_m: float = 0.03
    max_gap_beams: int = 1
    silhouette_margin_m: float = 0.10
    min_line_chi2: float = 6.0
    fit_chi2_prob: float = 0.999
    min_points: int = 4
    expected_radius_m: float = LANDMARK_RADIUS_M
    radius_tolerance_m: float = 0.05
    max_residual_m: float = 0.03
    max_inscribed_angle_rad: float = np.deg2rad(160.0)
    range_noise_std_m: float = 0.01 / 3.0
    range_noise_frac: float = 0.035 / 3.0
    range_floor_m: float = 0.002
    bearing_floor_rad: float = 0.002
    refine_with_expected_radius: bool = True
    sensor_offset_xy: tuple[float, float] = (SCAN_OFFSET_X_M, 0.0)

    def __post_init__(self) -> None:
        positive = ("max_range_m", "cluster_threshold_m", "expected_radius_m", "radius_tolerance_m", "max_residual_m")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        nonneg = (
            "cluster_threshold_per_m",
            "silhouette_margin_m",
            "min_line_chi2",
            "range_noise_std_m",
            "range_noise_frac",
            "range_floor_m",
            "bearing_floor_rad",
        )
        for name in nonneg:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not 0.0 < self.fit_chi2_prob < 1.0:
            raise ValueError(f"fit_chi2_prob must be in (0, 1), got {self.fit_chi2_prob}")
        if int(self.max_gap_beams) != self.max_gap_beams or self.max_gap_beams < 0:
            raise ValueError(f"max_gap_beams must be an integer >= 0, got {self.max_gap_beams}")
        if int(self.min_points) != self.min_points or self.min_points < 3:
            raise ValueError(f"min_points must be an integer >= 3 (a circle needs 3 points), got {self.min_points}")
        if not (np.pi / 2 <= self.max_inscribed_angle_rad <= np.pi):
            raise ValueError(f"max_inscribed_angle_rad must be in [pi/2, pi], got {self.max_inscribed_angle_rad}")
        if len(self.sensor_offset_xy) != 2 or not np.all(np.isfinite(self.sensor_offset_xy)):
            raise ValueError(f"sensor_offset_xy must be a finite (x, y), got {self.sensor_offset_xy!r}")
        if self.range_floor_m == 0 and self.range_noise_std_m == 0 and self.range_noise_frac == 0:
            raise ValueError("range noise and floor are all 0: R would be singular")


@dataclass(frozen=True, slots=True)
class CircleFit:
    """Fitted circle: ``center`` (2,) and ``radius_m`` in the points' frame; ``residual_m`` is the RMS
    geometric distance of the points to the circle. A collinear input gives radius inf, centre NaN."""

    center: FloatArray
    radius_m: float
    residual_m: float


# ---------------------------------------------------------------------------------------- scan
def validate_scan(
    ranges: NDArray[np.floating] | list[float],
    valid: NDArray[np.bool_] | NDArray[np.integer] | list[bool],
    angles_rad: NDArray[np.floating] | list[float] | None,
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
    """Shape checks shared by landmark extraction and the grid update.

    Returns (ranges float64, returned mask, angles) where ``returned = valid & finite & range > 0``.
    Raises ValueError for non-1-D or mismatched shapes, an empty scan, non-finite angles, and a
    scan whose length is not ``LIDAR_BEAMS`` (360) when ``angles_rad`` is None.
    """
    r = np.asarray(ranges, dtype=np.float64)
    v = np.asarray(valid)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"ranges must be a non-empty 1-D array, got shape {r.shape}")
    if v.shape != r.shape:
        raise ValueError(f"valid must have the shape of ranges {r.shape}, got {v.shape}")
    if v.dtype != np.bool_:
        if not (np.issubdtype(v.dtype, np.integer) or np.issubdtype(v.dtype, np.floating)):
            raise ValueError(f"valid must be bool or 0/1 integers, got dtype {v.dtype}")
        v = v != 0
    if angles_rad is None:
        if r.size != LIDAR_BEAMS:
            raise ValueError(
                f"a scan of {r.size} beams needs angles_rad (the default is {LIDAR_BEAMS} beams at i degrees)"
            )
        a: FloatArray = np.arange(r.size, dtype=np.float64) * (2.0 * np.pi / r.size)
    else:
        a = np.asarray(angles_rad, dtype=np.float64)
        if a.shape != r.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"angles_rad must be finite with the shape of ranges {r.shape}, got {a.shape}")
    with np.errstate(invalid="ignore"):
        returned = v & np.isfinite(r) & (r > 0)
    return r, returned, a


def scan_points(ranges: FloatArray, angles_rad: FloatArray) -> FloatArray:
    """Polar -> Cartesian in the scan frame: (B, 2)."""
    return np.stack([ranges * np.cos(angles_rad), ranges * np.sin(angles_rad)], axis=1)


def _is_closed(angles: FloatArray) -> bool:
    """True if beam 0 follows beam B-1 by about one beam spacing (a full 360-degree scan)."""
    if angles.size < 3:
        return False
    step = float(np.median(np.diff(angles)))
    if step <= 0:
        return False
    gap = float(np.mod(angles[0] - angles[-1], 2.0 * np.pi))
    return abs(gap - step) < 0.5 * step


# ---------------------------------------------------------------------------------------- fit
def fit_circle(points: FloatArray) -> CircleFit:
    """Circle (x-a)^2 + (y-b)^2 = R^2 (eq. 4.2) by centroid-shifted algebraic least squares via SVD.

    The algebraic form A z + B x + C y + D = 0 with z = x^2 + y^2 is solved on centroid-shifted
    coordinates with the SVD of [z, x, y, 1]; the "hyper" constraint of Al-Sharadqah & Chernov
    (2009) removes the essential bias of the plain Kasa fit, so short noisy arcs are not shrunk.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"points must be (N >= 3, 2), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    centroid = p.mean(axis=0)
    q = p - centroid  # centroid shift
    z = np.einsum("ij,ij->i", q, q)
    design = np.column_stack([z, q, np.ones(len(q))])  # rows [z, x, y, 1]
    _, s, vt = np.linalg.svd(design, full_matrices=False)
    if s[0] == 0.0:
        return CircleFit(np.full(2, np.nan), float("inf"), float("inf"))
    if s[-1] < 1e-12 * s[0]:  # points exactly on a circle (or a line): null vector of the design
        coef = vt[-1]
    else:
        y_mat = vt.T @ np.diag(s) @ vt
        zm = float(z.mean())
        n_inv = np.array([[0.0, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0], [0.5, 0, 0, -2.0 * zm]])
        w, v = np.linalg.eigh(y_mat @ n_inv @ y_mat)
        k = int(np.flatnonzero(w > 0)[0]) if np.any(w > 0) else int(np.argmin(np.abs(w)))
        coef = vt.T @ ((vt @ v[:, k]) / s)  # solve Y A = A*
    a0, b0, c0, d0 = coef
    if abs(a0) < 1e-12 * max(abs(b0), abs(c0), 1e-300):  # A -> 0: a straight line
        return CircleFit(np.full(2, np.nan), float("inf"), float("inf"))
    center_local = np.array([-b0 / (2 * a0), -c0 / (2 * a0)])
    disc = b0 * b0 + c0 * c0 - 4 * a0 * d0
    radius = float(np.sqrt(max(disc, 0.0)) / (2 * abs(a0)))
    center = center_local + centroid
    residual = float(np.sqrt(np.mean((np.linalg.norm(p - center, axis=1) - radius) ** 2)))
    return CircleFit(center, radius, residual)


def fit_circle_known_radius(
    points: FloatArray, radius_m: float, center0: FloatArray | None = None, iterations: int = 20
) -> CircleFit:
    """Centre of a circle of known radius: Gauss-Newton on sum_i (|p_i - c| - R)^2 over c only.

    ``center0`` defaults to the centroid pushed back by R along the ray from the origin (the sensor),
    i.e. the arc is assumed to face the sensor. With R known the problem stays well conditioned on
    short arcs where the free fit (3 unknowns) cannot separate centre from radius.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"points must be finite (N >= 2, 2), got shape {p.shape}")
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"radius_m must be finite and > 0, got {radius_m}")
    if center0 is None:
        m = p.mean(axis=0)
        c = m + radius_m * m / max(float(np.linalg.norm(m)), 1e-12)
    else:
        c = np.asarray(center0, dtype=np.float64).copy()
    for _ in range(iterations):
        dx, dy = p[:, 0] - c[0], p[:, 1] - c[1]
        dist = np.maximum(np.hypot(dx, dy), 1e-12)
        nx, ny = dx / dist, dy / dist  # d residual / d c = -n
        a, b, d = nx @ nx, nx @ ny, ny @ ny  # J^T J = [[a, b], [b, d]]
        det = a * d - b * b
        if det <= 1e-12 * (a + d) ** 2:
            break  # all normals parallel: the centre is not observable
        res = dist - radius_m
        gx, gy = nx @ res, ny @ res
        step = np.array([d * gx - b * gy, a * gy - b * gx]) / det  # c <- c - (J^T J)^-1 J^T r
        c = c + step
        if step @ step < 1e-20:
            break
    residual = float(np.sqrt(np.mean((np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]) - radius_m) ** 2)))
    return CircleFit(c, float(radius_m), residual)


def _center_covariance(points: FloatArray, center: FloatArray, sigma_r: FloatArray, radius_fixed: bool) -> FloatArray:
    """Covariance of the geometric-fit centre for independent range noise along each beam.

    Linearised fit: d_i = |p_i - c| - R, J = d d / d(c[, R]) = [-n_i^T (, -1)]. A range error dr_i
    moves p_i along the beam u_i and d_i by (n_i . u_i) dr_i, so
    Cov = (J^T J)^-1 J^T W J (J^T J)^-1 with W = diag(sigma_i^2 (n_i . u_i)^2).
    """
    d = points - center
    n = d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
    u = points / np.maximum(np.linalg.norm(points, axis=1), 1e-12)[:, None]  # beam directions (scan frame)
    w = (sigma_r * np.einsum("ij,ij->i", n, u)) ** 2
    jac = -n if radius_fixed else np.column_stack([-n, -np.ones(len(n))])
    jtj_inv = np.linalg.pinv(jac.T @ jac)
    cov = jtj_inv @ (jac.T * w) @ jac @ jtj_inv
    return cov[:2, :2]


def _line_sse(pts: FloatArray) -> float:
    """Sum of squared orthogonal distances to the total-least-squares line (smallest singular value^2)."""
    s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    return float(s[-1] ** 2)


def _mean_inscribed_angle(pts: FloatArray) -> float:
    """Mean angle A-P-B over interior points P of an ordered cluster with endpoints A, B.

    On a circular arc every interior point sees the chord under the same angle (pi - arc/2):
    about 90-100 degrees for a pillar seen from outside, 180 for a straight wall.
    """
    a, b, mid = pts[0], pts[-1], pts[1:-1]
    va, vb = a - mid, b - mid
    cos = np.einsum("ij,ij->i", va, vb) / np.maximum(np.linalg.norm(va, axis=1) * np.linalg.norm(vb, axis=1), 1e-300)
    return float(np.mean(np.arccos(np.clip(cos, -1.0, 1.0))))


def _is_silhouette(
    r: FloatArray, returned: NDArray[np.bool_], first: int, last: int, closed: bool, cfg: LandmarkConfig
) -> bool:
    """Both cluster ends are depth discontinuities: the beam just outside sees no return, or a range
    differing from the edge point's by more than ``margin_m`` (background behind, or an occluder in
    front). A free-standing pillar always is; a piece of wall that the noise split off its neighbours
    is not (its neighbours lie at about the same range), nor is a clipped end of a non-closed scan.
    """
    b = r.size
    for edge, nb in ((first, first - 1), (last, last + 1)):
        if not closed and (nb < 0 or nb >= b):
            return False
        nb %= b
        # margin + 3 sigma of the difference of two noisy ranges
        margin = cfg.silhouette_margin_m + 3.0 * np.sqrt(2.0) * _range_sigma(r[edge], cfg)
        if returned[nb] and abs(r[nb] - r[edge]) <= margin:
            return False
    return True


# ---------------------------------------------------------------------------------------- pipeline
@lru_cache(maxsize=1024)
def _chi2_quantile(prob: float, dof: int) -> float:
    return float(chi2.ppf(prob, dof))


def _range_sigma(r: FloatArray | float, cfg: LandmarkConfig) -> FloatArray:
    """Per-point 1-sigma range noise sigma(r) = max(std, frac * r)."""
    return np.maximum(cfg.range_noise_std_m, cfg.range_noise_frac * np.asarray(r))


def _threshold(r: FloatArray | float, cfg: LandmarkConfig) -> FloatArray:
    """Cluster break distance at range r: fixed part + a part growing with beam spacing and noise."""
    return cfg.cluster_threshold_m + cfg.cluster_threshold_per_m * np.asarray(r)


def _clusters(
    pts: FloatArray, rng: FloatArray, idx: NDArray[np.int64], n_beams: int, closed: bool, cfg: LandmarkConfig
) -> list[NDArray[np.int64]]:
    """Index arrays (into ``pts``, ordered along the scan) of clusters with >= min_points points."""
    n = len(pts)
    if n == 0:
        return []
    gap = np.diff(idx) - 1  # invalid beams between consecutive points
    dist = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    thr = _threshold(np.minimum(rng[:-1], rng[1:]), cfg)
    brk = (dist >= thr) | (gap > cfg.max_gap_beams)
    starts = np.concatenate([[0], np.flatnonzero(brk) + 1])
    ends = np.concatenate([starts[1:], [n]])
    order = np.arange(n)
    if closed and len(starts) > 1:
        wrap_gap = idx[0] + n_beams - idx[-1] - 1
        thr_wrap = _threshold(np.minimum(rng[0], rng[-1]), cfg)
        if wrap_gap <= cfg.max_gap_beams and np.linalg.norm(pts[0] - pts[-1]) < thr_wrap:
            # wrap-around merge: the last cluster continues into the first one
            s_last = starts[-1]
            order = np.concatenate([np.arange(s_last, n), np.arange(0, s_last)])
            shift = n - s_last
            starts = np.concatenate([[0], starts[1:-1] + shift])
            ends = np.concatenate([starts[1:], [n]])
    keep = (ends - starts) >= cfg.min_points
    return [order[s:e] for s, e in zip(starts[keep], ends[keep], strict=True)]


def extract_landmarks(
    ranges: NDArray[np.floating] | list[float],
    valid: NDArray[np.bool_] | NDArray[np.integer] | list[bool],
    config: LandmarkConfig | None = None,
    angles_rad: NDArray[np.floating] | list[float] | None = None,
) -> list[Detection]:
    """Detect cylinders in one scan; returns detections in the ROBOT frame (section 4.2).

    ``ranges`` (B,) [m] with 0.0 = no return; beam i at ``angles_rad[i]`` (default i degrees CCW for
    B = 360). Each detection's z = (range, bearing) of the fitted centre shifted by
    ``config.sensor_offset_xy`` (scan frame -> base_footprint); R = G Sigma_c G^T + floors, with
    Sigma_c from the linearised fit and G the Cartesian -> polar Jacobian.
    """
    cfg = config or LandmarkConfig()
    r, returned, angles = validate_scan(ranges, valid, angles_rad)
    returned &= r <= cfg.max_range_m  # farther readings are not points (and cannot overflow)
    idx = np.flatnonzero(returned)
    pts = scan_points(r[idx], angles[idx])
    offset = np.asarray(cfg.sensor_offset_xy, dtype=np.float64)
    max_extent = 2.0 * (cfg.expected_radius_m + cfg.radius_tolerance_m) + cfg.max_residual_m
    out: list[Detection] = []
    closed = _is_closed(angles)
    for members in _clusters(pts, r[idx], idx, r.size, closed, cfg):
        cp = pts[members]
        if not _is_silhouette(r, returned, idx[members[0]], idx[members[-1]], closed, cfg):
            continue  # the surface continues past the cluster: a fragment of a wall
        if np.max(np.linalg.norm(cp - cp.mean(axis=0), axis=1)) > max_extent:
            continue  # wider than any acceptable circle: a wall
        fit = fit_circle(cp)
        if not np.isfinite(fit.radius_m) or abs(fit.radius_m - cfg.expected_radius_m) > cfg.radius_tolerance_m:
            continue
        if fit.residual_m > cfg.max_residual_m:
            continue  # a corner: two lines fit a circle badly
        if np.linalg.norm(fit.center) <= np.mean(np.linalg.norm(cp, axis=1)):
            continue  # arc bulges away from the sensor: a concave corner, not a pillar
        if len(cp) >= 3 and _mean_inscribed_angle(cp) > cfg.max_inscribed_angle_rad:
            continue  # nearly straight
        sigma_r = _range_sigma(r[idx[members]], cfg)
        known = fit_circle_known_radius(cp, cfg.expected_radius_m, fit.center)
        sse_known = len(cp) * known.residual_m**2
        if sse_known > _chi2_quantile(cfg.fit_chi2_prob, len(cp) - 2) * float(np.mean(sigma_r**2)):
            continue  # residuals too large for the range noise: not a circle of the expected radius
        if _line_sse(cp) - sse_known < cfg.min_line_chi2 * float(np.mean(sigma_r**2)):
            continue  # a straight line explains the points as well as the pillar (distant wall piece)
        if cfg.refine_with_expected_radius:
            center = known.center
            cov_c = _center_covariance(cp, center, sigma_r, radius_fixed=True)
        else:
            center = fit.center
            cov_c = _center_covariance(cp, center, sigma_r, radius_fixed=False)
        c_robot = center + offset  # scan frame -> robot frame (no rotation between them)
        rho = float(np.hypot(*c_robot))
        if not np.isfinite(rho) or rho <= 0:
            continue
        phi = float(np.arctan2(c_robot[1], c_robot[0]))
        g = np.array([[c_robot[0] / rho, c_robot[1] / rho], [-c_robot[1] / rho**2, c_robot[0] / rho**2]])
        cov_z = g @ cov_c @ g.T + np.diag([cfg.range_floor_m**2, cfg.bearing_floor_rad**2])
        cov_z = 0.5 * (cov_z + cov_z.T)
        out.append(Detection(np.array([rho, phi]), cov_z, fit.radius_m, len(cp), fit.residual_m))
    return out

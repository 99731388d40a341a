"""Cylinder landmarks from a 2D scan (design document section 4.2, "Feature Extraction").

Pipeline: scan (ranges + validity) -> Cartesian points in the scan frame -> clusters of consecutive
points (with the wrap-around merge when the scan covers the full circle) -> circle fit per cluster (eq.
4.2, centroid-shifted algebraic least squares solved with SVD) -> filters ->
:class:`~navgym.slam.types.Detection` in the robot frame with a covariance from the fit. A cluster is
kept only if (in order): both its ends are depth discontinuities (silhouette: a wall piece split off by
noise is not), it is no wider than a pillar, the free fit's radius is within ``radius_tolerance_m`` of
``expected_radius_m`` with RMS residual <= ``max_residual_m`` (corners fit badly; a straight cluster
fits a huge circle), the centre lies farther from the sensor than the points (near side; rejects concave
corners), the mean inscribed angle is below ``max_inscribed_angle_rad`` (straightness), the known-radius
fit's residuals pass a chi-square test against the range noise, and that circle beats the best straight
line by ``min_line_chi2`` sigma^2 (distant wall pieces seen through gaps).

Conventions (decided here, tested in ``tests/slam/test_landmarks.py``):

- A point exists for beam i iff ``valid[i]`` and its range is in (0, max_range_m] -- with a
  :class:`~navgym.robot.description.LidarGeometry`, in [range_min_m, min(range_max_m, max_range_m)]
  (``max_range_m`` None: the scanner's range_max_m, 3.5 m for the LDS-01 without a geometry). NaN, inf, 0,
  negative and out-of-window ranges are simply not points (never an error): garbage yields no detection.
- Clustering runs over the valid points in beam order. Two consecutive points join one cluster if
  their Euclidean distance is below ``cluster_threshold_m + cluster_threshold_per_m * r`` (r the
  nearer range: beam spacing and noise grow with range) AND at most ``max_gap_beams`` invalid
  beams lie between them (default 1: a single dropped beam inside a pillar does not split it; two
  do). ``max_gap_beams=0`` makes every invalid beam a break.
- The scan is treated as closed (beam 0 follows beam B-1) when it spans the full circle: for a
  geometry, ``LidarGeometry.full_circle`` (B x increment = 2 pi); for bare angles, when the step from
  the last beam to the first is about one beam spacing. The last and first clusters are then merged under
  the same rule, and a cluster ending at beam B-1 looks at beam 0 for its silhouette. An open scan (e.g.
  683 beams over 240 degrees) never wraps: a cluster touching either end of it is clipped (no silhouette)
  and gives no detection. Nothing else depends on the beam count or spacing: gaps are counted in beams,
  distances in metres.

Implementation: validation and the polar -> Cartesian points are numpy; clustering
with the silhouette test (:mod:`navgym.slam.clustering`) and the fits with the other acceptance tests
(:mod:`navgym.slam.circle_fit`) are two numba kernels, so a scan costs ~0.2 ms instead of ~2-3 ms of
per-cluster numpy calls (``python -m benchmarks mapping``). A cached kernel calls only kernels of its
own module: numba's cache does not notice edits to callees in other files.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from navgym.constants import LANDMARK_RADIUS_M, LIDAR_MAX_RANGE_M, SCAN_OFFSET_X_M
from navgym.robot.description import LidarGeometry
from navgym.robot.sensor_models import lds01_range_std_m
from navgym.slam.circle_fit import CircleFit, accept_circles_nb, fit_circle, fit_circle_known_radius
from navgym.slam.clustering import scan_is_closed, scan_points, silhouette_clusters_nb, validate_scan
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

    ``range_noise``: per-point 1-sigma range noise sigma(r) of the fit tests and the detection covariance:
    "lds01" is the datasheet precision, :func:`navgym.robot.sensor_models.lds01_range_std_m` (+-10 mm
    below 0.5 m, +-3.5 % x r from 0.5 m; the function the simulators draw from) with the band read as
    ``range_band_sigmas`` sigma (2, the conservative 95 % reading of a datasheet bound); "constant" is
    ``range_noise_std_m`` at every range (an ablation matched to a Gaussian or exact simulated lidar).
    Model-error floor of R (added in quadrature, so R never collapses for clusters with many points and
    covers what the fit does not model): ``range_floor_m`` (2 mm fit floor with a range offset of +-10 mm
    read as a uniform bound, 10 mm / sqrt(3)) / ``bearing_floor_rad``; ``range_floor_frac`` x range for a
    range-scale error (+-1 % read as a uniform bound: 1 % / sqrt(3)); the offset and scale tolerances are
    stated here (inside the LDS-01 datasheet accuracy band of +-15 mm / +-5 %, issue 11's datasheet level);
    ``radius_prior_std_m`` for the pillar radius, a prior of ``expected_radius_m`` with this tolerance
    (+-5 mm manufacturing tolerance read as a uniform bound: 5 mm / sqrt(3)): the known-radius centre
    moves along the line of sight by the radius error, so its variance adds to the range variance.
    ``refine_with_expected_radius``: after the algebraic fit has passed the filters, re-estimate the
    centre by Gauss-Newton on the geometric distance with the radius fixed to ``expected_radius_m``
    (much better conditioned on short arcs; the free fit still decides acceptance).
    """

    max_range_m: float | None = None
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
    range_noise: str = "lds01"
    range_band_sigmas: float = 2.0
    range_noise_std_m: float = 0.0
    range_floor_m: float = float(np.hypot(0.002, 0.010 / np.sqrt(3.0)))
    bearing_floor_rad: float = 0.002
    range_floor_frac: float = 0.01 / np.sqrt(3.0)
    radius_prior_std_m: float = 0.005 / np.sqrt(3.0)
    refine_with_expected_radius: bool = True
    sensor_offset_xy: tuple[float, float] = (SCAN_OFFSET_X_M, 0.0)

    def __post_init__(self) -> None:
        positive = (
            "cluster_threshold_m",
            "expected_radius_m",
            "radius_tolerance_m",
            "max_residual_m",
            "range_band_sigmas",
        )
        if self.max_range_m is not None and not (np.isfinite(self.max_range_m) and self.max_range_m > 0):
            raise ValueError(f"max_range_m must be finite and > 0 or None (the lidar's), got {self.max_range_m}")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        nonneg = (
            "cluster_threshold_per_m",
            "silhouette_margin_m",
            "min_line_chi2",
            "range_noise_std_m",
            "range_floor_m",
            "bearing_floor_rad",
            "range_floor_frac",
            "radius_prior_std_m",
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
        if self.range_noise not in ("lds01", "constant"):
            raise ValueError(f"range_noise must be 'lds01' or 'constant', got {self.range_noise!r}")
        if self.range_noise == "constant" and self.range_noise_std_m == 0 and self.range_floor_m == 0:
            raise ValueError("range_noise='constant' with range_noise_std_m = range_floor_m = 0: R is singular")

    def range_std_m(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per-point 1-sigma range noise [m] at measured ranges r (see ``range_noise``)."""
        if self.range_noise == "lds01":
            return lds01_range_std_m(r, self.range_band_sigmas)
        return np.full(np.shape(r), self.range_noise_std_m)


# ---------------------------------------------------------------------------------------- pipeline
@lru_cache(maxsize=64)
def _chi2_table(prob: float, n_max: int) -> FloatArray:
    """chi2.ppf(prob, dof) for dof = 0..n_max (entry 0 unused: a cluster has >= 3 points, dof = n - 2)."""
    table = np.full(n_max + 1, np.inf)
    table[1:] = chi2.ppf(prob, np.arange(1, n_max + 1))
    table.setflags(write=False)
    return table


def extract_landmarks(
    ranges: NDArray[np.floating] | list[float],
    valid: NDArray[np.bool_] | NDArray[np.integer] | list[bool],
    config: LandmarkConfig | None = None,
    angles_rad: NDArray[np.floating] | list[float] | None = None,
    *,
    lidar: LidarGeometry | None = None,
) -> list[Detection]:
    """Detect cylinders in one scan; returns detections in the ROBOT frame (section 4.2).

    ``ranges`` (B,) [m] with 0.0 = no return; beam i at ``angles_rad[i]``, or as the scanner ``lidar``
    places it (its angles, range window and whether it wraps around), or by default i degrees CCW for
    B = 360 (the LDS-01). Each detection's z = (range, bearing) of the fitted centre shifted by
    ``config.sensor_offset_xy`` (scan frame -> base_footprint); R = G Sigma_c G^T + floors, with
    Sigma_c from the linearised fit and G the Cartesian -> polar Jacobian; floors per :class:`LandmarkConfig`.
    """
    cfg = config or LandmarkConfig()
    r, returned, angles = validate_scan(ranges, valid, angles_rad, lidar=lidar)
    max_range = cfg.max_range_m
    if max_range is None:
        max_range = LIDAR_MAX_RANGE_M if lidar is None else lidar.range_max_m
    returned &= r <= max_range  # farther readings are not points (and cannot overflow)
    idx = np.flatnonzero(returned)
    sigma_beam = np.ascontiguousarray(cfg.range_std_m(r), dtype=np.float64)  # the sensor model, per beam
    pts = scan_points(r[idx], angles[idx])
    rng = r[idx]
    order, starts, ends = silhouette_clusters_nb(
        pts,
        rng,
        idx,
        np.ascontiguousarray(r),
        returned,
        scan_is_closed(angles, lidar),
        float(cfg.cluster_threshold_m),
        float(cfg.cluster_threshold_per_m),
        int(cfg.max_gap_beams),
        int(cfg.min_points),
        float(cfg.silhouette_margin_m),
        sigma_beam,
    )
    rows = accept_circles_nb(
        pts,
        rng,
        order,
        starts,
        ends,
        _chi2_table(cfg.fit_chi2_prob, r.size),
        float(cfg.expected_radius_m),
        float(cfg.radius_tolerance_m),
        float(cfg.max_residual_m),
        float(cfg.max_inscribed_angle_rad),
        sigma_beam[idx],
        float(cfg.min_line_chi2),
        bool(cfg.refine_with_expected_radius),
        float(cfg.sensor_offset_xy[0]),
        float(cfg.sensor_offset_xy[1]),
        float(cfg.range_floor_m),
        float(cfg.bearing_floor_rad),
    )
    out = []
    for row in rows:
        R = row[2:6].reshape(2, 2).copy()
        R[0, 0] += (cfg.range_floor_frac * row[0]) ** 2 + cfg.radius_prior_std_m**2  # model-error floor
        out.append(Detection(row[0:2].copy(), R, float(row[6]), int(row[7]), float(row[8])))
    return out

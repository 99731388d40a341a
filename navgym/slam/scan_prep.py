"""A frame's scan made ready for the SLAM pipeline: de-skewed over the step's motion, every beam at its own
angle, and binned back to the scanner's angles for what a LaserScan holds (:mod:`navgym.slam.deskew`,
:mod:`navgym.slam.wheel_ramp`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.geometry import FloatArray
from navgym.robot.backend import SensorFrame
from navgym.robot.description import LidarGeometry
from navgym.slam.clustering import is_closed
from navgym.slam.deskew import beam_times, bin_points, deskew_points, points_polar
from navgym.slam.ekf_config import EKFConfig
from navgym.slam.settings import SlamSettings
from navgym.slam.wheel_ramp import intra_step_poses

__all__ = ["PreparedScan", "prepare_scan"]


@dataclass(frozen=True, slots=True)
class PreparedScan:
    """A frame's scan as the pipeline uses it: every beam at its own angle (de-skewed, un-binned); and, on
    demand (:meth:`binned`, the pipeline's ``last_scan``: what a LaserScan holds), binned to the scanner's
    angles. ``moved``: the moved end points and the binning's parameters (None: the scan as it came)."""

    ranges_m: FloatArray
    valid: NDArray[np.bool_]
    angles_rad: FloatArray
    moved: tuple[FloatArray, NDArray[np.bool_], FloatArray, float, float, float, float] | None = None

    @classmethod
    def raw(cls, scan: FloatArray, valid: NDArray[np.bool_], angles_rad: FloatArray) -> PreparedScan:
        """The scan as it came (nothing to de-skew)."""
        return cls(scan, valid, angles_rad)

    def binned(self) -> tuple[FloatArray, NDArray[np.bool_]]:
        """(ranges, valid) at the scanner's beam angles (:func:`bin_points` of the moved points)."""
        if self.moved is None:
            return self.ranges_m, self.valid
        pts, ok, off, inc, a0, lo, hi = self.moved
        out = bin_points(pts, ok, off, self.ranges_m.size, inc, a0, lo, hi)
        return out.ranges_m, out.valid


def prepare_scan(
    frame: SensorFrame,
    pose_before: FloatArray,
    pose_after: FloatArray,
    dphi: FloatArray,
    dt_s: float,
    wheel_rates: FloatArray,
    settings: SlamSettings,
    ekf_config: EKFConfig,
    angles_rad: FloatArray,
    geometry: LidarGeometry | None,
    sensor_offset_xy: tuple[float, float],
) -> tuple[PreparedScan, FloatArray]:
    """(the scan moved into the frame pose, each wheel's rate at the step's end).

    Beam i was measured at its own time over the revolution ending at the scan stamp (:func:`beam_times`),
    from the pose of this step's motion: ``pose_before`` at its start, ``pose_after`` (the prediction) at
    its end, the wheels ramping from ``wheel_rates`` at ``settings.deskew_wheel_accel_radps2`` between
    (:func:`intra_step_poses`, from the encoder increments ``dphi`` over ``dt_s``). The moved points keep
    their exact angles (:func:`points_polar`); ``PreparedScan.binned`` bins the same points when asked.
    ``settings.deskew`` "off", or "auto" with ``extras["scan_deskewed"]``: the scan as it came.
    """
    scan = np.asarray(frame.scan, dtype=np.float64)
    valid = np.asarray(frame.valid, dtype=bool)
    s = settings
    if s.deskew == "off" or (s.deskew == "auto" and bool(frame.extras.get("scan_deskewed", False))):
        return PreparedScan.raw(scan, valid, angles_rad), wheel_rates
    period = s.scan_period_s
    stamp = float(frame.extras.get("scan_stamp_s", frame.stamp_s))
    step = dt_s if dt_s > 0.0 else period
    ts, poses, rates = intra_step_poses(
        pose_before, pose_after, dphi, wheel_rates, step, s.deskew_wheel_accel_radps2,
        ekf_config.wheel_radius_m, ekf_config.half_track_m,
    )  # fmt: skip
    if not np.any(poses != poses[-1]):  # no motion over the period: the scan as it came
        return PreparedScan.raw(scan, valid, angles_rad), rates
    off = np.asarray(sensor_offset_xy, dtype=np.float64)
    t_beam = beam_times(stamp, scan.size, period)
    pts, ok = deskew_points(
        scan, valid, t_beam, stamp - step + ts, poses, stamp, angles_rad=angles_rad, sensor_offset_xy=(off[0], off[1])
    )
    g = geometry
    full = g.full_circle if g is not None else is_closed(angles_rad)
    r, v, a = points_polar(pts, ok, off, angles_rad, full)
    inc = 2.0 * np.pi / scan.size if g is None else g.angle_increment_rad
    a0 = 0.0 if g is None else g.angle_min_rad
    lo, hi = (0.0, np.inf) if g is None else (g.range_min_m, g.range_max_m)
    return PreparedScan(r, v, a, (pts, ok, off, inc, a0, max(lo, 1e-9), hi)), rates

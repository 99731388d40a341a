"""The SLAM component: sensor frames in; pose estimate, covariance, landmark map and occupancy grid out.

Pure numpy over :mod:`navgym.slam`, usable without Gymnasium (a recorded log replays through it frame by
frame). Per frame (design document Algorithm 1 and section 4.4):

1. predict with the encoder tick increments since the last frame (Algorithm 1 lines 3-5, eq. 3.19-3.22),
   the gyro's heading change fused in (:mod:`navgym.slam.gyro`, ``gyro``), and dead-reckon the same
   ticks with the same model, encoders only (the odometry baseline);
2. de-skew the scan with that motion (:mod:`navgym.slam.deskew`; a rotating lidar measured each beam at
   its own time over the revolution), then extract cylinder detections (section 4.2) within ``landmark_max_range_m``;
3. associate and correct (lines 6-18, eq. 4.3); while lost, a detection near a confirmed landmark may
   not start a new one (it re-localises against it or is dropped);
4. manage the landmarks (:mod:`navgym.slam.landmark_book`): confirm tentative ones after repeated
   detections, merge statistically identical ones, prune tentative ones never confirmed;
5. optionally (``scan_match``) match the scan against the grid and fuse the matched pose
   (:mod:`navgym.slam.scan_match`), the localisation source where there are no pillars;
6. raise or clear the lost flag (NIS persistently high, or no localising update for a long stretch);
7. ray-cast the scan into the occupancy grid from the corrected pose (eq. 4.6-4.7).

>>> pipe = SlamPipeline(SlamSettings())
>>> est = pipe.reset(first_frame, start_pose=(x0, y0, th0), bounds=(xmin, ymin, xmax, ymax))
>>> est = pipe.step(next_frame)   # est.pose, est.pose_cov, pipe.landmarks, pipe.grid
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from navgym.geometry import FloatArray, as_pose, transform_points
from navgym.robot.backend import SensorFrame
from navgym.robot.description import LidarGeometry
from navgym.robot.sensing import SensingProfile
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.slam.ekf import EKFSLAM, EKFConfig, UpdateStats
from navgym.slam.grid import OccupancyGrid
from navgym.slam.hit_means import HitMeans
from navgym.slam.landmark_book import LandmarkBook, LostMonitor, relocalise
from navgym.slam.landmarks import extract_landmarks
from navgym.slam.motion import (
    body_twist,
    motion_jacobian,
    motion_jacobian_wheels,
    motion_model,
    ticks_to_wheel_increments,
    wheel_process_noise,
)
from navgym.slam.scan_match import MatchMap, match_scan, scan_points
from navgym.slam.scan_prep import PreparedScan, prepare_scan
from navgym.slam.settings import SlamSettings
from navgym.slam.types import Detection

__all__ = ["SlamEstimate", "SlamPipeline", "dead_reckoning_step"]

log = logging.getLogger(__name__)

Bounds = tuple[float, float, float, float]  # xmin, ymin, xmax, ymax [m]


@dataclass(frozen=True, slots=True)
class SlamEstimate:
    """What the pipeline knows after one frame (arrays are copies)."""

    pose: FloatArray  # EKF pose (x, y, theta), world frame
    pose_cov: FloatArray  # (3, 3)
    odom_pose: FloatArray  # dead reckoning of the same ticks
    odom_cov: FloatArray
    map_pose: FloatArray  # the pose that mapped the grid (per ``pose_source``)
    map_pose_cov: FloatArray
    stats: UpdateStats  # association outcome of this frame's detections
    n_detections: int
    sources: tuple[str, ...]  # what updated the pose: "odometry", "gyro", "relocalisation", "landmarks", "scan_match"
    lost: bool
    steps_since_localised: int
    n_confirmed: int
    n_tentative: int
    merged: int  # landmark merges this frame
    pruned: int  # tentative landmarks pruned this frame


def dead_reckoning_step(
    pose: FloatArray, cov: FloatArray, dticks: NDArray[np.int64], config: EKFConfig
) -> tuple[FloatArray, FloatArray]:
    """One odometry-only step from encoder tick increments, with the filter's motion model and noise:
    pose' = g(pose, u) (eq. 3.20/3.21), Sigma' = A Sigma A^T + W Q W^T (eq. 3.22, Q in wheel space)."""
    dphi = ticks_to_wheel_increments(dticks)  # eq. 3.19 input
    u = body_twist(dphi, config.wheel_radius_m, config.half_track_m)
    a = motion_jacobian(pose, u)
    w = motion_jacobian_wheels(pose, dphi, config.wheel_radius_m, config.half_track_m)
    q = wheel_process_noise(dphi, config.motion_noise)
    return motion_model(pose, u), a @ cov @ a.T + w @ q @ w.T


class SlamPipeline:
    """EKF-SLAM with landmark management and occupancy mapping over :class:`SensorFrame` s.

    ``settings`` decide everything (:class:`~navgym.slam.settings.SlamSettings`); ``odometry`` / ``lidar`` /
    ``sensing`` (the simulator's error models) are read only for the ``noise_model="oracle"`` ablation.
    ``angles_rad``: beam angles (default i degrees CCW for 360 beams), or ``geometry``: the scanner as a
    :class:`~navgym.robot.description.LidarGeometry` (any beam count and field of view).
    """

    def __init__(
        self,
        settings: SlamSettings | None = None,
        *,
        odometry: OdometryNoiseConfig | None = None,
        lidar: LidarConfig | None = None,
        sensing: str | SensingProfile | None = None,
        angles_rad: Sequence[float] | FloatArray | None = None,
        geometry: LidarGeometry | None = None,
    ) -> None:
        self.settings = settings or SlamSettings()
        if not isinstance(self.settings, SlamSettings):
            raise ValueError(f"settings must be a SlamSettings, got {type(self.settings).__name__}")
        self.ekf_config, self.landmark_config = self.settings.resolve(odometry, lidar, sensing)
        self._gate_d2 = self.ekf_config.gate_d2  # chi2.ppf once, not per frame
        self._match_gate = float(chi2.ppf(self.settings.scan_match_gate_prob, 3))
        self._mmap: MatchMap | None = None
        self._frames_since_map = 0
        self._no_landmark_steps = 0  # steps in a row without a landmark association
        if geometry is not None and angles_rad is not None:
            raise ValueError("give the scanner as geometry or as angles_rad, not both")
        self.geometry = geometry
        if geometry is not None:
            angles_rad = geometry.angles_rad
        n = 360 if angles_rad is None else len(angles_rad)
        self.angles_rad: FloatArray = (
            np.arange(n, dtype=np.float64) * (2.0 * np.pi / n)
            if angles_rad is None
            else np.asarray(angles_rad, dtype=np.float64)
        )
        self.ekf = EKFSLAM(np.zeros(3), self.ekf_config)
        self.grid = OccupancyGrid(1.0, 1.0, self.settings.grid_resolution_m)
        self._hits = HitMeans(self.grid)  # the scans' end points per cell, for the scan matcher
        self.book = LandmarkBook(self.settings)
        self.monitor = LostMonitor(self.settings)
        self._odom = np.zeros(3)
        self._odom_cov = np.zeros((3, 3))
        self._ticks = np.zeros(2, dtype=np.int64)
        self._stamp = 0.0
        self._wheel_rates = np.zeros(2)  # each wheel's rate at the end of the last period (the ramp model)
        self._true: FloatArray | None = None
        self._last: SlamEstimate | None = None
        self._used: PreparedScan | None = None  # the last frame's scan as used

    # ------------------------------------------------------------------ frames in
    def reset(self, frame: SensorFrame, start_pose: object, bounds: Bounds | None = None) -> SlamEstimate:
        """Start afresh at the known ``start_pose`` (zero covariance, section 4.1) and process the first
        frame (no prediction). ``bounds`` of the world size the grid (plus ``grid_margin_m``); None (real
        robot): a ``real_grid_size_m`` square centred on the start."""
        start = as_pose(start_pose)
        self.ekf = EKFSLAM(start, self.ekf_config)
        self.book = LandmarkBook(self.settings)
        self.monitor = LostMonitor(self.settings)
        self._odom, self._odom_cov = start.copy(), np.zeros((3, 3))
        self._new_grid(start, bounds)
        self._mmap = None
        self._no_landmark_steps = 0
        return self.resume(frame)

    def resume(self, frame: SensorFrame) -> SlamEstimate:
        """Continue with the same filter, landmarks and grid from a frame whose encoder counts restarted
        (a new episode on the same map): the frame is one more update at the current pose."""
        self._ticks = np.asarray(frame.ticks, dtype=np.int64).copy()
        self._stamp = float(frame.stamp_s)
        self._wheel_rates = np.zeros(2)  # an episode starts at rest
        scan, valid = np.asarray(frame.scan, dtype=np.float64), np.asarray(frame.valid, dtype=bool)
        return self._perceive(frame, PreparedScan.raw(scan, valid, self.angles_rad), predicted=False)

    def step(self, frame: SensorFrame) -> SlamEstimate:
        """Predict with the tick increments since the previous frame, de-skew its scan with that motion,
        then update and map with it."""
        ticks = np.asarray(frame.ticks, dtype=np.int64)
        dticks, self._ticks = ticks - self._ticks, ticks.copy()
        before = self.ekf.pose
        dt, self._stamp = float(frame.stamp_s) - self._stamp, float(frame.stamp_s)
        gyro = self._gyro_increment(frame, dt)
        self.ekf.predict(dticks, gyro)  # Algorithm 1 lines 3-5 (with the gyro's heading change fused)
        self._odom, self._odom_cov = dead_reckoning_step(self._odom, self._odom_cov, dticks, self.ekf_config)
        used = self._deskewed(frame, before, ticks_to_wheel_increments(dticks), dt)
        return self._perceive(frame, used, predicted=True, gyro=gyro is not None)

    def _gyro_increment(self, frame: SensorFrame, dt: float) -> tuple[float, float] | None:
        """(heading change [rad], duration [s]) from the frame's mean yaw rate over the ``dt`` since the last
        frame, or None (no gyro in the frame, ``gyro="off"``, or a filter without gyro noise figures)."""
        rate = frame.imu_yaw_rate_radps
        if self.settings.gyro == "off" or rate is None or self.ekf_config.gyro_noise_density <= 0.0:
            return None
        if not (np.isfinite(rate) and dt > 0.0):
            log.warning("gyro reading %r over %r s not fused", rate, dt)
            return None
        return float(rate) * dt, dt

    def _deskewed(self, frame: SensorFrame, pose_before: FloatArray, dphi: FloatArray, dt_s: float) -> PreparedScan:
        """The frame's scan de-skewed over this step's motion (:func:`navgym.slam.scan_prep.prepare_scan`)."""
        used, self._wheel_rates = prepare_scan(
            frame,
            pose_before,
            self.ekf.pose,
            dphi,
            dt_s,
            self._wheel_rates,
            self.settings,
            self.ekf_config,
            self.angles_rad,
            self.geometry,
            self.landmark_config.sensor_offset_xy,
        )
        return used

    def detect(
        self, scan: FloatArray, valid: NDArray[np.bool_], angles_rad: FloatArray | None = None
    ) -> list[Detection]:
        """Landmark detections (section 4.2) whose centre is within ``landmark_max_range_m``. Far clusters
        are few points on a wall cut by the 3.5 m range limit and can pass the circle test. (Masking the
        far beams before extraction instead cuts walls into new fragments, so the whole scan is used.)
        ``angles_rad``: the beams' own angles (a de-skewed scan), default the scanner's."""
        g = self.geometry
        if angles_rad is not None and angles_rad is not self.angles_rad:
            if g is not None:  # the scanner's range window, as extract_landmarks(lidar=g) applies it
                valid = valid & (scan >= g.range_min_m) & (scan <= g.range_max_m)
            dets = extract_landmarks(scan, valid, self.landmark_config, angles_rad=angles_rad)
        elif g is not None:  # its angles, range window and whether the scan wraps around
            dets = extract_landmarks(scan, valid, self.landmark_config, lidar=g)
        else:
            dets = extract_landmarks(scan, valid, self.landmark_config, angles_rad=self.angles_rad)
        return [d for d in dets if d.z[0] <= self.settings.landmark_max_range_m]

    # ------------------------------------------------------------------ state out
    @property
    def last_scan(self) -> tuple[FloatArray, NDArray[np.bool_]] | None:
        """The last frame's scan as used (de-skewed), binned to the scanner's beam angles; None before any."""
        return None if self._used is None else self._used.binned()

    @property
    def last(self) -> SlamEstimate:
        if self._last is None:
            raise RuntimeError("SlamPipeline: no frame processed yet (call reset first)")
        return self._last

    @property
    def pose(self) -> FloatArray:
        return self.ekf.pose

    @property
    def pose_cov(self) -> FloatArray:
        return self.ekf.pose_cov

    @property
    def odom_pose(self) -> FloatArray:
        return self._odom.copy()

    @property
    def odom_pose_cov(self) -> FloatArray:
        return self._odom_cov.copy()

    @property
    def confirmed(self) -> NDArray[np.bool_]:
        """Per landmark in the filter's state: confirmed (True) or tentative."""
        return self.book.confirmed.copy()

    @property
    def landmarks(self) -> FloatArray:
        """Confirmed landmark positions (M, 2) [m]: the landmark map (tentative ones are left out)."""
        return self.ekf.landmarks[self.book.confirmed]

    @property
    def landmark_covs(self) -> FloatArray:
        """Marginal covariances (M, 2, 2) of ``landmarks``."""
        return self.ekf.landmark_covs[self.book.confirmed]

    def map_pose(self) -> tuple[FloatArray, FloatArray]:
        """(pose, covariance) that maps the grid, per ``settings.pose_source``."""
        src = self.settings.pose_source
        if src == "ekf":
            return self.ekf.pose, self.ekf.pose_cov
        if src == "odom":
            return self._odom.copy(), self._odom_cov.copy()
        if self._true is None:
            raise RuntimeError("pose_source='gt' needs frames with ground truth (SensorFrame.pose_true)")
        return self._true.copy(), np.zeros((3, 3))

    # ------------------------------------------------------------------ internals
    def _scan_match(self, scan: FloatArray, valid: NDArray[np.bool_], angles_rad: FloatArray) -> bool:
        """Match the (de-skewed) scan against the grid built so far (:mod:`navgym.slam.scan_match`) and fuse
        the matched pose as a pose measurement with the match's covariance, gated at
        chi2.ppf(scan_match_gate_prob, 3); before this scan is added to the grid. True if fused."""
        s = self.settings
        if self._mmap is None or self._frames_since_map >= s.scan_match_rebuild_steps:
            self._mmap = MatchMap(self.grid, hits=self._hits if s.scan_match_hit_means else None)
            self._frames_since_map = 0
        if self._mmap.n_occupied == 0:
            return False
        pts = scan_points(scan, valid, angles_rad, sensor_offset_xy=self.landmark_config.sensor_offset_xy)
        res = match_scan(self._mmap, pts, self.ekf.pose)
        if not res.ok:
            return False
        floor = np.diag([s.scan_match_floor_xy_m**2] * 2 + [s.scan_match_floor_rad**2])
        nis = self.ekf.pose_measurement_update(res.pose, res.cov + floor, gate_d2=self._match_gate)
        return nis <= self._match_gate

    def _new_grid(self, start: FloatArray, bounds: Bounds | None) -> None:
        s = self.settings
        if bounds is not None:
            xmin, ymin, xmax, ymax = (float(v) for v in bounds)
            m = s.grid_margin_m
            origin, w, h = (xmin - m, ymin - m), xmax - xmin + 2 * m, ymax - ymin + 2 * m
        else:
            half = s.real_grid_size_m / 2.0
            origin, w, h = (start[0] - half, start[1] - half), s.real_grid_size_m, s.real_grid_size_m
        g = self.grid
        if (
            g.origin_xy == (float(origin[0]), float(origin[1]))
            and g.resolution_m == s.grid_resolution_m
            and g.extent_m[1] - g.extent_m[0] >= w - 1e-9
            and (g.extent_m[3] - g.extent_m[2] >= h - 1e-9)
        ):
            g.log_odds[:] = 0.0  # same grid: clear it instead of reallocating
            g.observed[:] = False
        else:
            self.grid = OccupancyGrid(w, h, s.grid_resolution_m, origin_xy=origin)
        if self._hits.fits(self.grid):
            self._hits.clear()
        else:
            self._hits = HitMeans(self.grid)

    def _perceive(self, frame: SensorFrame, used: PreparedScan, *, predicted: bool, gyro: bool = False) -> SlamEstimate:
        scan, valid, angles = used.ranges_m, used.valid, used.angles_rad
        self._used = used
        self._true = None if frame.pose_true is None else np.asarray(frame.pose_true, dtype=np.float64).copy()
        dets = self.detect(scan, valid, angles)
        mon, st_ = self.monitor, self.settings
        relocalised = False
        if mon.lost and not mon.fixed:  # search a pose against the map instead of trusting the gates
            lm = self.landmarks
            prior = mon.steps_since_localised <= st_.relocalise_prior_steps
            hyp = relocalise(
                self.ekf.pose, self.ekf.pose_cov, dets, lm, min_inliers=min(3, max(2, len(lm))), use_prior=prior
            )
            if hyp is not None:
                r = np.diag([st_.relocalise_std_xy_m**2] * 2 + [st_.relocalise_std_rad**2])
                self.ekf.pose_measurement_update(hyp, r)
                mon.fixed = relocalised = True
                log.info("SLAM re-localised at %s", np.round(hyp, 3).tolist())
        searching = mon.lost and not mon.fixed
        n_before = self.ekf.n_landmarks
        if searching:  # from a pose known to be wrong: no association with the map and no new landmark
            stats = UpdateStats(0, 0, len(dets), (), (-1,) * len(dets))
        else:
            allowed = self.book.new_allowed(self.ekf, dets, lost=mon.lost)
            stats = self.ekf.update(dets, new_allowed=allowed)  # Algorithm 1 lines 6-18
        self.book.record(stats, n_before)
        merged, pruned = self.book.maintain(self.ekf)
        matched = False
        self._frames_since_map += 1  # frames mapped since the matcher's table was built
        self._no_landmark_steps = 0 if stats.associated else self._no_landmark_steps + 1
        wanted = st_.scan_match == "on" or (
            st_.scan_match == "auto"
            and (not self.book.confirmed.any() or self._no_landmark_steps >= st_.scan_match_after_steps)
        )  # "auto": only where the landmarks do not localise (a match is not independent of them: same map)
        if wanted and predicted and not searching:
            matched = self._scan_match(scan, valid, angles)
        localised = stats.associated > 0 or matched
        has_map = bool(self.book.confirmed.any())
        if mon.observe(stats.nis, localised, gate_d2=self._gate_d2, has_map=has_map) and not mon.fixed:
            self.ekf.inflate_pose_cov(np.diag([st_.lost_inflation_xy_m**2] * 2 + [st_.lost_inflation_rad**2]))
            log.info("SLAM lost (%s): pose covariance inflated, re-localising", mon.reason)
        pose, cov = self.map_pose()
        if not (mon.lost and not mon.fixed and self.settings.pose_source == "ekf"):
            off = self.landmark_config.sensor_offset_xy
            self.grid.update(pose, scan, valid, angles_rad=angles, sensor_offset_xy=off)  # eq. 4.6-4.7
            if st_.scan_match != "off" and st_.scan_match_hit_means:  # where in its cells each wall was seen
                pts = scan_points(scan, valid, angles, sensor_offset_xy=off, max_range_m=self.grid.config.max_range_m)
                self._hits.add(transform_points(pose, pts))
        sources = (
            (("odometry",) if predicted else ())
            + (("gyro",) if gyro else ())
            + (("relocalisation",) if relocalised else ())
            + (("landmarks",) if stats.associated > 0 else ())
            + (("scan_match",) if matched else ())
        )
        self._last = SlamEstimate(
            pose=self.ekf.pose,
            pose_cov=self.ekf.pose_cov,
            odom_pose=self._odom.copy(),
            odom_cov=self._odom_cov.copy(),
            map_pose=pose,
            map_pose_cov=cov,
            stats=stats,
            n_detections=len(dets),
            sources=sources,
            lost=self.monitor.lost,
            steps_since_localised=self.monitor.steps_since_localised,
            n_confirmed=int(self.book.confirmed.sum()),
            n_tentative=int((~self.book.confirmed).sum()),
            merged=merged,
            pruned=pruned,
        )
        return self._last

"""Landmark-free SLAM for recorded logs: odometry prediction, scan-to-map matching, occupancy mapping.

Real buildings have no surveyed pillars, so a log from another robot (``navgym.replay``) is localised
against the map it builds: a pose-only EKF predicts with the odometry increment between scans (any
odometry: ticks or poses, composed as SE(2) increments, eq. 3.19-3.21 already applied by whoever made the
poses), matches each scan to the grid built so far (:func:`navgym.slam.scan_match.match_scan`, a full
pose measurement with its covariance), fuses it (Joseph form, gated on the NIS), and ray-casts the scan
into the grid from the corrected pose (eq. 4.6-4.7). It takes any planar lidar (:class:`LidarGeometry`).

With ``loop_closure`` set (the default), the filtered poses also feed a keyframe pose graph
(:mod:`navgym.slam.loop_closure`): a keyframe that comes back to a place seen at least ``min_age_s`` earlier
is matched against a submap of that place over a wide window, an accepted match becomes a loop edge, the
graph is solved (sparse Levenberg-Marquardt, Huber-robust; :mod:`navgym.slam.pose_graph`), the filter
continues from the corrected pose, and the grid is ray-cast again from the corrected poses when the
correction is large enough to matter (``rebuild_min_m`` / ``rebuild_min_rad``). :meth:`ScanSlam.trajectory`
gives every scan's pose from the final graph (the smoothed trajectory); ``step`` returns the online one.

Process noise is stated as an owner would state odometry quality, not tuned to a log: the translation
error grows with distance (``trans_noise_frac``), the heading error with the turn (``rot_noise_frac``)
and with distance (``rot_per_m_rad``), plus a floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from navgym.geometry import FloatArray, se2_compose, se2_inverse, wrap_angle
from navgym.robot.description import LidarGeometry
from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.loop_closure import LoopCloser, LoopClosureSettings
from navgym.slam.scan_match import MatchMap, MatchResult, ScanMatchConfig, match_scan, scan_points

__all__ = ["ScanSlam", "ScanSlamSettings", "ScanSlamStep"]


@dataclass(frozen=True, slots=True)
class ScanSlamSettings:
    resolution_m: float = 0.05
    max_range_m: float = 8.0  # beams are used (and mapped) up to this range
    trans_noise_frac: float = 0.10  # 1-sigma translation error per metre driven
    rot_noise_frac: float = 0.15  # 1-sigma heading error per radian turned (a 10 % turn over-read is ~0.7 sigma)
    rot_per_m_rad: float = 0.05  # 1-sigma heading error per metre driven
    floor_m: float = 1e-3
    floor_rad: float = 1e-3
    # A floor on the match's covariance for the map's own error: the grid was built from earlier estimates,
    # so a match is relative to a map that is itself off by about the pose error it was built with.
    map_floor_m: float = 0.03
    map_floor_rad: float = math.radians(1.0)
    rebuild_every: int = 3  # scans between match-map rebuilds (the distance transform is the cost)
    # NIS gate of a match (chi-square, 3 dof). Wide on purpose: on the real logs the matcher's covariance is
    # optimistic, and a 0.999 gate rejected 38 % of the matches on Mines exp1 (the filter then drifts).
    gate_prob: float = 1.0 - 1e-12
    # sigma_m 0.05: a 5 cm grid plus the URG-04LX's +-1-3 cm, with surface roughness (0.03 fused worse)
    match: ScanMatchConfig = field(
        default_factory=lambda: ScanMatchConfig(sigma_m=0.05, window_xy_m=0.3, window_theta_rad=math.radians(8.0))
    )
    loop_closure: LoopClosureSettings | None = field(default_factory=LoopClosureSettings)  # None: filter only
    # after a loop closure, the grid is ray-cast again from the corrected poses only if the newest pose moved
    # by more than this (a small correction leaves the map as it is: the rebuild costs a pass over all scans)
    rebuild_min_m: float = 0.05
    rebuild_min_rad: float = math.radians(1.0)

    def __post_init__(self) -> None:
        for name in (
            "resolution_m",
            "max_range_m",
            "floor_m",
            "floor_rad",
            "map_floor_m",
            "map_floor_rad",
            "rebuild_min_m",
            "rebuild_min_rad",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("trans_noise_frac", "rot_noise_frac", "rot_per_m_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not (isinstance(self.rebuild_every, int) and self.rebuild_every >= 1):
            raise ValueError(f"rebuild_every must be an int >= 1, got {self.rebuild_every!r}")
        if not 0.0 < self.gate_prob < 1.0:
            raise ValueError(f"gate_prob must be in (0, 1), got {self.gate_prob}")


@dataclass(frozen=True, slots=True)
class ScanSlamStep:
    pose: FloatArray
    cov: FloatArray
    match: MatchResult | None  # None on the first scan (nothing to match against yet)
    fused: bool
    nis: float | None
    loop_closed: bool = False  # this scan closed a loop (the pose is the graph's corrected one)


class ScanSlam:
    """Pose-only EKF + occupancy grid for one lidar mounted ``lidar_x_m`` ahead of the odometry point."""

    def __init__(
        self,
        lidar: LidarGeometry,
        lidar_x_m: float,
        bounds: tuple[float, float, float, float],
        settings: ScanSlamSettings | None = None,
    ) -> None:
        self.settings = s = settings or ScanSlamSettings()
        self.lidar = lidar
        self.lidar_x_m = float(lidar_x_m)
        xmin, ymin, xmax, ymax = (float(b) for b in bounds)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"bounds must be (xmin, ymin, xmax, ymax) with max > min, got {bounds}")
        r = min(s.max_range_m, lidar.range_max_m)
        self._range_m = r
        cfg = GridConfig(max_range_m=r, no_return_clear_m=0.0)  # a no-return beam clears nothing here
        self.grid = OccupancyGrid(xmax - xmin, ymax - ymin, s.resolution_m, (xmin, ymin), cfg)
        self._angles = lidar.angles_rad
        self._gate = float(chi2.ppf(s.gate_prob, 3))  # one-sided: only a large NIS is implausible
        self.pose = np.zeros(3)
        self.cov = np.zeros((3, 3))
        # covariance of the pose relative to the last keyframe (world axes), for the keyframe link: the same
        # prediction and fusion as self.cov with the keyframe's pose held exact, restarted at each keyframe
        self.rel_cov = np.zeros((3, 3))
        self._odom: FloatArray | None = None
        self._mmap: MatchMap | None = None
        self._since_rebuild = 0
        self.n_fused = 0
        self.n_rejected = 0
        self.n_rebuilds = 0
        self._n_steps = 0
        lc = s.loop_closure
        self.closer = None if lc is None else LoopCloser(lidar, self.lidar_x_m, r, s.resolution_m, s.match, lc)

    def reset(self, start_pose: FloatArray, odom_pose: FloatArray) -> None:
        self.pose = np.asarray(start_pose, dtype=np.float64).reshape(3).copy()
        self.cov = np.zeros((3, 3))
        self.rel_cov = np.zeros((3, 3))
        self._odom = np.asarray(odom_pose, dtype=np.float64).reshape(3).copy()
        self._mmap = None

    def _predict(self, odom: FloatArray) -> None:
        s = self.settings
        if self._odom is None:
            raise RuntimeError("call reset() before step()")
        d = se2_compose(se2_inverse(self._odom), odom)  # the odometry increment in the robot frame
        self._odom = odom.copy()
        dist = math.hypot(d[0], d[1])
        th = self.pose[2]
        self.pose = se2_compose(self.pose, d)
        # A = d g / d x for pose (+) d: identity plus the heading's lever arm on the translation
        c, sn = math.cos(th), math.sin(th)
        a = np.eye(3)
        a[0, 2] = -sn * d[0] - c * d[1]
        a[1, 2] = c * d[0] - sn * d[1]
        st = s.trans_noise_frac * dist + s.floor_m
        sr = s.rot_noise_frac * abs(d[2]) + s.rot_per_m_rad * dist + s.floor_rad
        rot = np.array([[c, -sn], [sn, c]])
        q = np.zeros((3, 3))
        q[:2, :2] = rot @ np.diag([st**2, (0.5 * st) ** 2]) @ rot.T  # along-track error > cross-track
        q[2, 2] = sr**2
        self.cov = a @ self.cov @ a.T + q  # P = A P A^T + Q (eq. 3.13's form for a pose-only state)
        self.rel_cov = a @ self.rel_cov @ a.T + q

    def step(
        self, odom_pose: FloatArray, ranges_m: FloatArray, valid: np.ndarray, stamp_s: float | None = None
    ) -> ScanSlamStep:
        """One scan with the odometry pose at its time: predict, match + fuse, map (+ keyframe / loop closure).
        ``stamp_s``: the scan's time (loop candidates must be ``min_age_s`` older); None counts scans at the
        lidar's ``scan_period_s`` (0.1 s if it has none)."""
        if stamp_s is None:
            stamp_s = self._n_steps * (self.lidar.scan_period_s or 0.1)
        elif not math.isfinite(stamp_s):
            raise ValueError(f"stamp_s must be finite or None, got {stamp_s}")
        self._n_steps += 1
        self._predict(np.asarray(odom_pose, dtype=np.float64).reshape(3))
        lid = self.lidar
        pts = scan_points(
            ranges_m,
            np.asarray(valid, dtype=bool),
            self._angles,
            sensor_offset_xy=(self.lidar_x_m, 0.0),
            min_range_m=lid.range_min_m,
            max_range_m=self._range_m,
        )
        result: MatchResult | None = None
        fused, nis = False, None
        if self._mmap is None or self._since_rebuild >= self.settings.rebuild_every:
            if self.grid.observed.any():
                local = self.grid.window((self.pose[0], self.pose[1]), self._range_m + 1.0)
                self._mmap = MatchMap(local, self.settings.match)
                self._since_rebuild = 0
        self._since_rebuild += 1
        if self._mmap is not None:
            result = match_scan(self._mmap, pts, self.pose)
            if result.ok:
                fused, nis = self._fuse(result)
        self.grid.update(self.pose, ranges_m, valid, self._angles, (self.lidar_x_m, 0.0))
        closed = False
        if self.closer is not None:
            is_kf, closed = self.closer.add_scan(
                self.pose, stamp_s, np.asarray(ranges_m), np.asarray(valid, dtype=bool), self.rel_cov
            )
            if is_kf:
                self.rel_cov = np.zeros((3, 3))  # the next link starts at this keyframe
            if closed:
                new = self.closer.current_pose()
                moved = math.hypot(*(new[:2] - self.pose[:2]))
                turned = abs(float(wrap_angle(new[2] - self.pose[2])))
                self.pose = new
                self.closer.sync_front()
                if moved > self.settings.rebuild_min_m or turned > self.settings.rebuild_min_rad:
                    self.grid = self.closer.rebuild_grid(self.grid)
                    self._mmap = None
                    self.n_rebuilds += 1
        return ScanSlamStep(self.pose.copy(), self.cov.copy(), result, fused, nis, closed)

    def trajectory(self) -> FloatArray | None:
        """(N, 3) every scan's pose from the final pose graph (smoothed), or None without loop closure."""
        return None if self.closer is None or not self.closer.n_keyframes else self.closer.scan_poses()

    def rebuild_grid(self) -> None:
        """Ray-cast the grid again from the graph's poses (e.g. once at the end of a log)."""
        if self.closer is not None and self.closer.n_keyframes:
            self.grid = self.closer.rebuild_grid(self.grid)
            self._mmap = None
            self.n_rebuilds += 1

    def _fuse(self, m: MatchResult) -> tuple[bool, float]:
        innov = m.pose - self.pose
        innov[2] = wrap_angle(innov[2])
        st = self.settings
        r = m.cov + np.diag([st.map_floor_m**2, st.map_floor_m**2, st.map_floor_rad**2])
        s_mat = self.cov + r  # S = H P H^T + R with H = I (a full-pose measurement)
        nis = float(innov @ np.linalg.solve(s_mat, innov))
        if nis > self._gate:
            self.n_rejected += 1
            return False, nis
        k = np.linalg.solve(s_mat, self.cov).T  # K = P H^T S^-1 (P and S symmetric)
        self.pose = self.pose + k @ innov
        self.pose[2] = wrap_angle(self.pose[2])
        i_k = np.eye(3) - k
        self.cov = i_k @ self.cov @ i_k.T + k @ r @ k.T  # Joseph form
        # the same match against the local map, for the pose relative to the last keyframe: its own gain
        k_rel = np.linalg.solve(self.rel_cov + r, self.rel_cov).T
        i_kr = np.eye(3) - k_rel
        self.rel_cov = i_kr @ self.rel_cov @ i_kr.T + k_rel @ r @ k_rel.T
        self.n_fused += 1
        return True, nis

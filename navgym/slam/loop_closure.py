"""Keyframes, loop closures and the pose graph behind :class:`navgym.slam.scan_slam.ScanSlam`.

The filter (front-end) gives each scan a pose; every ``keyframe_dist_m`` driven or ``keyframe_rot_rad``
turned the scan becomes a keyframe, a node of a :class:`~navgym.slam.pose_graph.PoseGraph` joined to the
previous keyframe by the front-end's relative pose. A keyframe that comes back within ``search_m`` of a
keyframe at least ``min_age_s`` older is matched (:func:`~navgym.slam.submap_match.match_submap`, wide window)
against a submap ray-cast from that old keyframe and its neighbours at their graph poses; a match that passes
the checks (inliers, covariance) becomes a loop edge, the graph is optimised (robust), closures whose residual
stays above ``reject_sigma`` after the solve are removed and the graph re-solved, and the caller rebuilds its
map from the corrected poses. Every scan's pose is its keyframe's graph pose composed with the scan's pose
relative to that keyframe (as the front-end saw it), so a correction moves all scans of a stretch together.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.geometry import FloatArray, se2_compose, se2_inverse, wrap_angle
from navgym.robot.description import LidarGeometry
from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.pose_graph import PoseGraph
from navgym.slam.scan_match import ScanMatchConfig
from navgym.slam.submap_match import match_submap

__all__ = ["LoopCloser", "LoopClosureSettings"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class LoopClosureSettings:
    keyframe_dist_m: float = 0.3  # a new keyframe every 0.3 m driven ...
    keyframe_rot_rad: float = math.radians(15.0)  # ... or 15 degrees turned
    min_age_s: float = 20.0  # a loop joins keyframes at least this far apart in time
    search_m: float = 4.0  # candidates within this distance (graph poses; views overlap further out)
    window_xy_m: float = 1.0  # wide search half-widths of a closure match
    window_theta_rad: float = math.radians(12.0)
    submap_size: int = 24  # the submap: up to this many old keyframes nearest to the new one
    # of the points that land on cells the submap observed, this many within 3 sigma of its walls (stricter
    # than the front-end: a wrong closure bends the whole map)
    min_inlier_fraction: float = 0.6
    max_std_m: float = 0.15  # a closure whose match covariance is wider than this along any axis is dropped
    max_std_rad: float = math.radians(3.0)
    cooldown: int = 3  # keyframes between closure attempts after an accepted closure
    reject_sigma: float = 5.0  # a closure still this many sigmas off after the solve is removed
    # The keyframe link's covariance: with ``link_from_front_end`` (and a front-end that passes it, as ScanSlam
    # does) the covariance of the new keyframe's pose relative to the previous one, propagated by the front-end
    # (odometry process noise, shrunk by each fused match; weak along a corridor where the matches are), plus
    # the floors below. Otherwise a stated 1-sigma model: a floor plus a fraction of the distance / turn.
    # Off by default: on the 7 real logs it moved the residual ratio both ways (exp1 0.72 -> 0.69, exp2 0.61 ->
    # 0.68, CMU 5 0.52 -> 0.48, CMU 4 0.70 -> 0.73; benchmarks/bench_replay.py), no net gain over the model.
    link_from_front_end: bool = False
    odo_floor_m: float = 0.02
    odo_frac: float = 0.05
    odo_floor_rad: float = math.radians(0.5)
    odo_rot_frac: float = 0.05
    odo_rot_per_m_rad: float = 0.01
    huber_k: float = 3.0
    # added to a closure match's covariance: the submap's own error (cell size, the old keyframes' poses)
    closure_floor_m: float = 0.05
    closure_floor_rad: float = math.radians(0.5)

    def __post_init__(self) -> None:
        for name in (
            "keyframe_dist_m",
            "keyframe_rot_rad",
            "search_m",
            "window_xy_m",
            "window_theta_rad",
            "max_std_m",
            "max_std_rad",
            "reject_sigma",
            "odo_floor_m",
            "odo_floor_rad",
            "huber_k",
            "closure_floor_m",
            "closure_floor_rad",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("min_age_s", "odo_frac", "odo_rot_frac", "odo_rot_per_m_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not 0.0 < self.min_inlier_fraction <= 1.0:
            raise ValueError(f"min_inlier_fraction must be in (0, 1], got {self.min_inlier_fraction}")
        for name, lo in (("submap_size", 1), ("cooldown", 0)):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= lo):
                raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")
        if self.window_theta_rad >= math.pi:
            raise ValueError(f"window_theta_rad must be < pi, got {self.window_theta_rad}")


@dataclass(frozen=True, slots=True)
class _Scan:
    keyframe: int  # the keyframe this scan hangs from
    rel: FloatArray  # its front-end pose in that keyframe's front-end frame
    ranges_m: NDArray[np.float32]
    valid: NDArray[np.bool_]


class LoopCloser:
    """Keyframe graph + loop closures over the scans a :class:`ScanSlam` has fused (see the module docstring)."""

    def __init__(
        self,
        lidar: LidarGeometry,
        lidar_x_m: float,
        max_range_m: float,
        resolution_m: float,
        match: ScanMatchConfig,
        settings: LoopClosureSettings | None = None,
    ) -> None:
        self.settings = settings or LoopClosureSettings()
        self.lidar, self.lidar_x_m, self._range_m, self._res = lidar, float(lidar_x_m), max_range_m, resolution_m
        # the matcher's own inlier / known checks are over all points; a submap covers part of a scan's view,
        # so they are relaxed here and the closure is judged on the points the submap can see (_try_close)
        self._match = dataclasses.replace(match, min_inlier_fraction=0.15, min_known_fraction=0.2)
        self.graph = PoseGraph(huber_k=self.settings.huber_k)
        self._kf_front: list[FloatArray] = []  # each keyframe's front-end pose (the graph's initial guess)
        self._kf_stamp: list[float] = []
        self._kf_scan: list[int] = []  # index of the keyframe's own scan
        self._scans: list[_Scan] = []
        self._cool = 0
        self.n_closures = 0
        self.n_attempts = 0
        self.n_removed = 0

    # ------------------------------------------------------------------ bookkeeping
    @property
    def n_keyframes(self) -> int:
        return len(self._kf_front)

    def _odo_info(self, z: FloatArray) -> FloatArray:
        s = self.settings
        dist = math.hypot(z[0], z[1])
        st = s.odo_floor_m + s.odo_frac * dist
        sr = s.odo_floor_rad + s.odo_rot_frac * abs(z[2]) + s.odo_rot_per_m_rad * dist
        return np.diag([1.0 / st**2, 1.0 / st**2, 1.0 / sr**2])

    def _link_info(self, z: FloatArray, rel_cov: FloatArray | None, heading_rad: float) -> FloatArray:
        """Information of a keyframe link: from the front-end's relative covariance ``rel_cov`` (world axes) when
        given and enabled, else the stated model (:meth:`_odo_info`). The edge error's translation is in the new
        node's frame (Grisetti et al. 2010 eq. (30): e_t = (R_i R_z)^T (t_j - t_i) - R_z^T t_z), so the world
        covariance is rotated by R_j^T = blockdiag(R(theta_j)^T, 1) before the floors are added."""
        s = self.settings
        if rel_cov is None or not s.link_from_front_end:
            return self._odo_info(z)
        c, sn = math.cos(heading_rad), math.sin(heading_rad)
        t = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
        cov = t @ np.asarray(rel_cov, dtype=np.float64) @ t.T + np.diag(
            [s.odo_floor_m**2, s.odo_floor_m**2, s.odo_floor_rad**2]
        )
        return np.asarray(np.linalg.inv(0.5 * (cov + cov.T)), dtype=np.float64)

    def add_scan(
        self,
        front_pose: FloatArray,
        stamp_s: float,
        ranges_m: NDArray[np.float32],
        valid: NDArray[np.bool_],
        rel_cov: FloatArray | None = None,
    ) -> tuple[bool, bool]:
        """Record one scan at its front-end pose. Returns (is_keyframe, closed_a_loop); after a closure the
        caller should move its pose to :meth:`current_pose` and rebuild its map (:meth:`rebuild_grid`).
        ``rel_cov``: the front-end's covariance (3, 3, world axes) of this pose relative to the last keyframe's
        (the caller restarts it from zero when this scan becomes a keyframe); None: the stated model."""
        if rel_cov is not None:
            rc = np.asarray(rel_cov, dtype=np.float64)
            if rc.shape != (3, 3) or not np.all(np.isfinite(rc)):
                raise ValueError(f"rel_cov must be a finite (3, 3) covariance or None, got {rel_cov!r}")
        s = self.settings
        pose = np.asarray(front_pose, dtype=np.float64).reshape(3)
        new_kf = not self._kf_front
        if not new_kf:
            d = se2_compose(se2_inverse(self._kf_front[-1]), pose)
            new_kf = math.hypot(d[0], d[1]) >= s.keyframe_dist_m or abs(d[2]) >= s.keyframe_rot_rad
        closed = False
        if new_kf:
            if self._kf_front:
                z = se2_compose(se2_inverse(self._kf_front[-1]), pose)
                z[2] = wrap_angle(z[2])
                prev_graph = self.graph.poses[-1]
                k = self.graph.add_node(se2_compose(prev_graph, z))  # graph guess: the last node + the increment
                self.graph.add_edge(k - 1, k, z, self._link_info(z, rel_cov, float(pose[2])))
            else:
                self.graph.add_node(pose)
            self._kf_front.append(pose.copy())
            self._kf_stamp.append(float(stamp_s))
            self._kf_scan.append(len(self._scans))
        kf = len(self._kf_front) - 1
        rel = se2_compose(se2_inverse(self._kf_front[kf]), pose)
        self._scans.append(_Scan(kf, rel, np.asarray(ranges_m, dtype=np.float32).copy(), np.asarray(valid).copy()))
        if new_kf and kf > 0:
            if self._cool > 0:
                self._cool -= 1
            else:
                closed = self._try_close(kf)
                if closed:
                    self._cool = s.cooldown
        return new_kf, closed

    def current_pose(self) -> FloatArray:
        """The newest scan's pose on the graph (its keyframe's graph pose (+) its relative pose)."""
        sc = self._scans[-1]
        return se2_compose(self.graph.poses[sc.keyframe], sc.rel)

    def sync_front(self) -> None:
        """After a correction, the newest keyframe's front-end pose becomes its graph pose (the front-end
        continues from there, so later relative poses stay consistent)."""
        self._kf_front[-1] = self.graph.poses[-1].copy()

    def scan_poses(self) -> FloatArray:
        """(N, 3) every recorded scan's pose from the graph."""
        g = self.graph.poses
        return np.array([se2_compose(g[sc.keyframe], sc.rel) for sc in self._scans])

    def rebuild_grid(self, like: OccupancyGrid) -> OccupancyGrid:
        """A fresh grid shaped like ``like`` with every recorded scan ray-cast at its graph pose."""
        grid = OccupancyGrid(1.0, 1.0, like.resolution_m, like.origin_xy, like.config)
        grid.log_odds = np.zeros_like(like.log_odds)
        grid.observed = np.zeros_like(like.observed)
        ang = self.lidar.angles_rad
        for p, sc in zip(self.scan_poses(), self._scans, strict=True):
            grid.update(p, sc.ranges_m, sc.valid, ang, (self.lidar_x_m, 0.0))
        return grid

    # ------------------------------------------------------------------ loop closing
    def _points(self, sc: _Scan) -> FloatArray:
        r = sc.ranges_m.astype(np.float64)
        a = self.lidar.angles_rad
        keep = sc.valid & np.isfinite(r) & (r >= self.lidar.range_min_m) & (r <= self._range_m)
        return np.column_stack([r[keep] * np.cos(a[keep]) + self.lidar_x_m, r[keep] * np.sin(a[keep])])

    def _try_close(self, k: int) -> bool:
        s = self.settings
        g = np.asarray(self.graph.poses)
        old = np.flatnonzero(np.asarray(self._kf_stamp) <= self._kf_stamp[k] - s.min_age_s)
        if old.size == 0:
            return False
        dist = np.hypot(g[old, 0] - g[k, 0], g[old, 1] - g[k, 1])
        if dist.min() > s.search_m:
            return False
        order = np.argsort(dist, kind="stable")
        j = int(old[order[0]])
        members = old[order[: s.submap_size]].tolist()
        self.n_attempts += 1
        half = self._range_m + s.window_xy_m + 0.5
        cfg = GridConfig(max_range_m=self._range_m, no_return_clear_m=0.0)
        sub = OccupancyGrid(2 * half, 2 * half, self._res, (g[k, 0] - half, g[k, 1] - half), cfg)
        ang = self.lidar.angles_rad
        for m in members:
            sc = self._scans[self._kf_scan[m]]
            sub.update(g[m], sc.ranges_m, sc.valid, ang, (self.lidar_x_m, 0.0))
        pts = self._points(self._scans[self._kf_scan[k]])
        res = match_submap(sub, pts, g[k], self._match, window_xy_m=s.window_xy_m, window_theta_rad=s.window_theta_rad)
        m = res.fine
        ev = np.linalg.eigvalsh(m.cov[:2, :2])
        std_m, std_rad = math.sqrt(max(float(ev[-1]), 0.0)), math.sqrt(max(float(m.cov[2, 2]), 0.0))
        inl = m.inlier_fraction / max(m.known_fraction, 1e-12)  # inliers among the points the submap can judge
        why = (
            m.reason
            if not m.ok
            else f"inliers {inl:.2f} of the known"
            if inl < s.min_inlier_fraction
            else f"std {std_m:.3f} m / {math.degrees(std_rad):.2f} deg"
            if std_m > s.max_std_m or std_rad > s.max_std_rad
            else ""
        )
        if why:
            log.debug("no closure %d -> %d: %s (coarse: %s)", j, k, why, res.coarse.reason or "ok")
            return False
        z = se2_compose(se2_inverse(g[j]), m.pose)  # keyframe k's matched pose in keyframe j's frame
        z[2] = wrap_angle(z[2])
        floor = np.diag([s.closure_floor_m**2, s.closure_floor_m**2, s.closure_floor_rad**2])
        info: FloatArray = np.asarray(np.linalg.inv(m.cov + floor), dtype=np.float64)
        self.graph.add_edge(j, k, z, info, kind="loop")
        self.graph.optimize()
        r = self.graph.residuals()
        bad = [i for i, e in enumerate(self.graph.edges) if e.kind == "loop" and r[i] > s.reject_sigma]
        if bad:
            self.graph.edges = [e for i, e in enumerate(self.graph.edges) if i not in set(bad)]
            self.n_removed += len(bad)
            self.graph.optimize()
        accepted = any(e.kind == "loop" and e.i == j and e.j == k for e in self.graph.edges)
        self.n_closures += int(accepted)
        if accepted:
            log.debug("loop closure %d -> %d (inliers %.2f)", j, k, m.inlier_fraction)
        return accepted

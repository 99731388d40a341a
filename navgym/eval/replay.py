"""Replay a recorded log through SLAM at full speed (or at a rate), score it without ground truth, report.

``replay_log`` runs :class:`navgym.slam.scan_slam.ScanSlam` (odometry prediction, scan-to-map matching,
occupancy mapping) over a :class:`navgym.replay.RobotLog`; ``write_replay_report`` writes what the demo
writes where it applies: trajectories (SLAM vs odometry), the map as PNG and as map_server
``map.pgm``/``map.yaml``, TUM files of both trajectories, and a summary with timing and the
leave-one-out map residual (:mod:`navgym.eval.consistency`) of both trajectories.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from navgym.eval.consistency import ConsistencyResult, leave_one_out_residual, mean_map_entropy, scan_points_world
from navgym.geometry import FloatArray, se2_compose, se2_inverse
from navgym.replay.logs import RobotLog
from navgym.slam.grid import OccupancyGrid
from navgym.slam.scan_slam import ScanSlam, ScanSlamSettings

__all__ = ["ReplayResult", "replay_log", "score_replay", "write_replay_report"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReplayResult:
    name: str
    stamps_s: FloatArray
    slam_poses: FloatArray  # (N, 3) in the map frame (the first odometry pose's frame)
    slam_covs: FloatArray  # (N, 3, 3)
    odom_poses: FloatArray  # (N, 3) the log's odometry in the same frame
    grid: OccupancyGrid
    n_fused: int
    n_rejected: int
    elapsed_s: float
    log_duration_s: float

    @property
    def speedup(self) -> float:
        """Log time over replay time (how many times faster than the robot recorded it)."""
        return self.log_duration_s / self.elapsed_s if self.elapsed_s > 0 else math.inf


def _bounds(log_: RobotLog, margin_m: float) -> tuple[float, float, float, float]:
    p = log_.odom_poses
    # odometry drifts: pad by the range plus a fraction of the distance driven
    pad = margin_m + 0.15 * log_.odom_distance_m
    return (p[:, 0].min() - pad, p[:, 1].min() - pad, p[:, 0].max() + pad, p[:, 1].max() + pad)


def replay_log(
    log_: RobotLog,
    settings: ScanSlamSettings | None = None,
    *,
    rate: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ReplayResult:
    """SLAM over every scan of ``log_``. ``rate``: replay at that multiple of real time (sleeping between
    scans), None = as fast as possible. ``progress(i, n)`` is called after each scan."""
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a finite multiple of real time > 0, or None for full speed; got {rate!r}")
    s = settings or ScanSlamSettings()
    slam = ScanSlam(log_.laser, log_.laser_x_m, _bounds(log_, min(s.max_range_m, log_.laser.range_max_m) + 1.0), s)
    first = log_.scans[0]
    slam.reset(first.odom_pose, first.odom_pose)
    n = len(log_.scans)
    poses, covs = np.zeros((n, 3)), np.zeros((n, 3, 3))
    t0 = time.perf_counter()
    for i, scan in enumerate(log_.scans):
        if rate is not None:
            due = t0 + (scan.stamp_s - first.stamp_s) / rate
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        step = slam.step(scan.odom_pose, scan.ranges_m, scan.valid)
        poses[i], covs[i] = step.pose, step.cov
        if progress is not None:
            progress(i + 1, n)
    elapsed = time.perf_counter() - t0
    return ReplayResult(
        name=log_.name,
        stamps_s=np.array([sc.stamp_s for sc in log_.scans]),
        slam_poses=poses,
        slam_covs=covs,
        odom_poses=log_.odom_poses,
        grid=slam.grid,
        n_fused=slam.n_fused,
        n_rejected=slam.n_rejected,
        elapsed_s=elapsed,
        log_duration_s=log_.duration_s,
    )


def score_replay(log_: RobotLog, result: ReplayResult, **kw: float) -> tuple[ConsistencyResult, ConsistencyResult]:
    """The leave-one-out map residual of the SLAM trajectory and of the odometry (same scans, same settings)."""
    ang = log_.laser.angles_rad

    def residual(poses: FloatArray) -> ConsistencyResult:
        pts = [
            scan_points_world(p, s.ranges_m, s.valid, ang, log_.laser_x_m)
            for p, s in zip(poses, log_.scans, strict=True)
        ]
        return leave_one_out_residual(pts, result.stamps_s, **kw)  # type: ignore[arg-type]

    return residual(result.slam_poses), residual(result.odom_poses)


def _aligned_start(poses: FloatArray) -> FloatArray:
    """Poses re-expressed so the first is the origin (what a TUM file of a log without ground truth holds)."""
    inv = se2_inverse(poses[0])
    return np.array([se2_compose(inv, p) for p in poses])


def write_replay_report(out: str | Path, log_: RobotLog, result: ReplayResult) -> dict[str, object]:
    """Write trajectories.png, map.png, map.pgm/map.yaml, slam.tum, odometry.tum and summary.json into ``out``."""
    from navgym.eval.plots import plot_map, plot_trajectories
    from navgym.eval.trajectory_io import write_tum
    from navgym.slam.map_io import save_map

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    slam_res, odom_res = score_replay(log_, result)
    ang = log_.laser.angles_rad

    def cloud(poses: FloatArray) -> FloatArray:
        return np.vstack(
            [
                scan_points_world(p, s.ranges_m, s.valid, ang, log_.laser_x_m)
                for p, s in zip(poses, log_.scans, strict=True)
            ]
        )

    plot_trajectories(
        out_dir / "trajectories.png",
        None,
        result.odom_poses,
        result.slam_poses,
        result.slam_covs,
        title=f"{log_.name}: SLAM vs odometry (no ground truth)",
    )
    plot_map(out_dir / "map.png", result.grid, traj=result.slam_poses, title=f"{log_.name}: occupancy grid (SLAM pose)")
    save_map(result.grid, out_dir / "map.yaml")
    write_tum(out_dir / "slam.tum", result.stamps_s, _aligned_start(result.slam_poses))
    write_tum(out_dir / "odometry.tum", result.stamps_s, _aligned_start(result.odom_poses))
    summary: dict[str, object] = {
        "log": log_.name,
        "scans": len(log_.scans),
        "beams": log_.laser.beams,
        "fov_deg": round(math.degrees(log_.laser.fov_rad), 2),
        "odometry": log_.odometry,
        "log_duration_s": round(result.log_duration_s, 2),
        "replay_s": round(result.elapsed_s, 2),
        "speedup": round(result.speedup, 1),
        "matches_fused": result.n_fused,
        "matches_rejected": result.n_rejected,
        "residual_slam_m": round(slam_res.mean_m, 4),
        "residual_odometry_m": round(odom_res.mean_m, 4),
        "residual_ratio": round(slam_res.mean_m / odom_res.mean_m, 3) if odom_res.mean_m > 0 else None,
        "residual_settings": {"window_s": 30.0, "cell_m": slam_res.cell_m, "cap_m": slam_res.cap_m},
        "map_entropy_slam": round(mean_map_entropy(cloud(result.slam_poses)), 3),
        "map_entropy_odometry": round(mean_map_entropy(cloud(result.odom_poses)), 3),
        "settings": {k: v for k, v in asdict(ScanSlamSettings()).items() if k != "match"},
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary

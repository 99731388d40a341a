"""Replay a recorded log through SLAM at full speed (or at a rate), score it without ground truth, report.

``replay_log`` runs :class:`navgym.slam.scan_slam.ScanSlam` (odometry prediction, scan-to-map matching,
occupancy mapping) over a :class:`navgym.replay.RobotLog`; ``write_replay_report`` writes what the demo
writes where it applies: trajectories (SLAM vs odometry), the map as PNG and as map_server
``map.pgm``/``map.yaml``, TUM files of both trajectories, and a summary with timing and the
leave-one-out map residual (:mod:`navgym.eval.consistency`) of both trajectories.
"""

from __future__ import annotations

import dataclasses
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

__all__ = ["ReplayResult", "replay_log", "replay_source", "score_replay", "write_replay_report"]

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
    pipeline: str = ""
    n_closures: int = 0  # loop closures accepted (scan-matching SLAM with loop closure)

    @property
    def speedup(self) -> float:
        """Log time over replay time (how many times faster than the robot recorded it)."""
        return self.log_duration_s / self.elapsed_s if self.elapsed_s > 0 else math.inf


def _bounds(log_: RobotLog, margin_m: float) -> tuple[float, float, float, float]:
    p = log_.odom_poses
    # odometry drifts: pad by the range plus a fraction of the distance driven
    pad = margin_m + 0.15 * log_.odom_distance_m
    return (p[:, 0].min() - pad, p[:, 1].min() - pad, p[:, 0].max() + pad, p[:, 1].max() + pad)


def _check_rate(rate: float | None) -> None:
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a finite multiple of real time > 0, or None for full speed; got {rate!r}")


def _pace(t0: float, t_log: float, rate: float | None) -> None:
    if rate is not None:
        wait = t0 + t_log / rate - time.perf_counter()
        if wait > 0:
            time.sleep(wait)


StepFn = Callable[[int], tuple[FloatArray, FloatArray, FloatArray, OccupancyGrid]]  # i -> pose, cov, odom, grid


def _drive(
    log_: RobotLog,
    step: StepFn,
    *,
    pipeline: str,
    rate: float | None,
    progress: Callable[[int, int], None] | None,
    on_step: Callable[[int, FloatArray, FloatArray, OccupancyGrid], None] | None,
) -> ReplayResult:
    """Run ``step(i)`` over every scan (paced to ``rate`` x real time if given) and collect the result."""
    _check_rate(rate)
    n = len(log_.scans)
    poses, covs, odom = np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3))
    grid: OccupancyGrid | None = None
    t0 = time.perf_counter()
    for i, scan in enumerate(log_.scans):
        _pace(t0, scan.stamp_s - log_.scans[0].stamp_s, rate)
        poses[i], covs[i], odom[i], grid = step(i)
        if on_step is not None:
            on_step(i, poses[i], covs[i], grid)
        if progress is not None:
            progress(i + 1, n)
    elapsed = time.perf_counter() - t0
    if grid is None:  # a RobotLog holds at least one scan (checked when it is built)
        raise RuntimeError(f"log {log_.name!r} has no scans")
    return ReplayResult(
        name=log_.name,
        stamps_s=np.array([sc.stamp_s for sc in log_.scans]),
        slam_poses=poses,
        slam_covs=covs,
        odom_poses=odom,
        grid=grid,
        n_fused=0,
        n_rejected=0,
        elapsed_s=elapsed,
        log_duration_s=log_.duration_s,
        pipeline=pipeline,
    )


def replay_log(
    log_: RobotLog,
    settings: ScanSlamSettings | None = None,
    *,
    rate: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[int, FloatArray, FloatArray, OccupancyGrid], None] | None = None,
) -> ReplayResult:
    """Landmark-free SLAM (:class:`ScanSlam`) over every scan of ``log_``, any robot and lidar. ``rate``:
    replay at that multiple of real time (sleeping between scans), None = as fast as possible.
    ``progress(i, n)`` after each scan; ``on_step(i, pose, cov, grid)`` too (e.g. an MCAP recorder)."""
    s = settings or ScanSlamSettings()
    slam = ScanSlam(log_.laser, log_.laser_x_m, _bounds(log_, min(s.max_range_m, log_.laser.range_max_m) + 1.0), s)
    slam.reset(log_.scans[0].odom_pose, log_.scans[0].odom_pose)

    def step(i: int) -> tuple[FloatArray, FloatArray, FloatArray, OccupancyGrid]:
        sc = log_.scans[i]
        st = slam.step(sc.odom_pose, sc.ranges_m, sc.valid, sc.stamp_s)
        return st.pose, st.cov, sc.odom_pose, slam.grid

    pipeline = "scan-matching SLAM (landmark-free" + (", loop closure)" if slam.closer is not None else ")")
    result = _drive(log_, step, pipeline=pipeline, rate=rate, progress=progress, on_step=on_step)
    smoothed = slam.trajectory()
    if smoothed is None:
        return dataclasses.replace(result, n_fused=slam.n_fused, n_rejected=slam.n_rejected)
    # the reported trajectory and map are the final pose graph's (every scan moved with its keyframe); the
    # final map is ray-cast once more from them, and that pass counts in the replay time
    t0 = time.perf_counter()
    slam.rebuild_grid()
    return dataclasses.replace(
        result,
        slam_poses=smoothed,
        grid=slam.grid,
        n_fused=slam.n_fused,
        n_rejected=slam.n_rejected,
        n_closures=slam.closer.n_closures if slam.closer is not None else 0,
        elapsed_s=result.elapsed_s + time.perf_counter() - t0,
    )


def replay_turtlebot3(
    log_: RobotLog,
    *,
    rate: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[int, FloatArray, FloatArray, OccupancyGrid], None] | None = None,
) -> ReplayResult:
    """A TurtleBot3 log (LDS-01 scans + encoder counts) through the same :class:`SlamPipeline` as the live
    env, frame by frame from a :class:`~navgym.replay.backend.ReplayBackend`, starting at the origin."""
    from navgym.replay.backend import ReplayBackend
    from navgym.robot.backend import Twist
    from navgym.slam.pipeline import SlamPipeline
    from navgym.slam.settings import SlamSettings

    backend = ReplayBackend(log_)
    pipe = SlamPipeline(SlamSettings())

    def step(i: int) -> tuple[FloatArray, FloatArray, FloatArray, OccupancyGrid]:
        est = pipe.reset(backend.reset(), np.zeros(3), None) if i == 0 else pipe.step(backend.step(Twist(0, 0), 0.0))
        return est.pose, est.pose_cov, pipe.odom_pose, pipe.grid

    return _drive(
        log_, step, pipeline="EKF-SLAM pipeline (as the live env)", rate=rate, progress=progress, on_step=on_step
    )


def replay_source(
    log_: RobotLog,
    *,
    rate: float | None = None,
    mcap: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ReplayResult:
    """Replay through the pipeline the log fits: a TurtleBot3 log (360-beam LDS-01 with wheel angles) goes
    through the live env's :class:`SlamPipeline`; any other robot's through the landmark-free
    :class:`ScanSlam`. ``mcap``: also write the replay as a rosbag2/MCAP (the run's /scan, /odom, /tf, /map)."""
    from navgym.robot.description import BURGER

    tb3 = (
        log_.laser.beams == BURGER.lidar.beams
        and log_.laser.full_circle
        and all(s.wheel_rad is not None for s in log_.scans)
    )
    if mcap is None:
        return (replay_turtlebot3 if tb3 else replay_log)(log_, rate=rate, progress=progress)
    from navgym.eval.ros_export import RosbagRecorder

    with RosbagRecorder(mcap, lidar=log_.laser, lidar_x_m=log_.laser_x_m) as rec:

        def record(i: int, pose: FloatArray, cov: FloatArray, grid: OccupancyGrid) -> None:
            s = log_.scans[i]
            rec.add_step(s.stamp_s, scan=s.ranges_m, odom_pose=s.odom_pose, slam_pose=pose, slam_cov=cov, grid=grid)

        return (replay_turtlebot3 if tb3 else replay_log)(log_, rate=rate, progress=progress, on_step=record)


def score_replay(log_: RobotLog, result: ReplayResult, **kw: float) -> tuple[ConsistencyResult, ConsistencyResult]:
    """The leave-one-out map residual of the SLAM trajectory and of the odometry (same scans, same settings;
    each beam's free space from the laser's position, eq. 4.7)."""
    ang = log_.laser.angles_rad

    def residual(poses: FloatArray) -> ConsistencyResult:
        pts = [
            scan_points_world(p, s.ranges_m, s.valid, ang, log_.laser_x_m)
            for p, s in zip(poses, log_.scans, strict=True)
        ]
        sensor = poses[:, :2] + log_.laser_x_m * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
        return leave_one_out_residual(pts, result.stamps_s, origins_xy=sensor, **kw)  # type: ignore[arg-type]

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
    try:
        scores: tuple[ConsistencyResult, ConsistencyResult] | None = score_replay(log_, result)
        why = ""
    except ValueError as exc:  # too short or never revisits: no residual, and the summary says why
        scores, why = None, str(exc)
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
        "pipeline": result.pipeline,
        "log_duration_s": round(result.log_duration_s, 2),
        "replay_s": round(result.elapsed_s, 2),
        "speedup": round(result.speedup, 1),
        "matches_fused": result.n_fused,
        "matches_rejected": result.n_rejected,
        "loop_closures": result.n_closures,
        "residual_slam_m": None if scores is None else round(scores[0].mean_m, 4),
        "residual_odometry_m": None if scores is None else round(scores[1].mean_m, 4),
        "residual_ratio": None if scores is None else round(scores[0].mean_m / max(scores[1].mean_m, 1e-12), 3),
        "residual_unavailable": why,
        "residual_settings": {
            "window_s": 30.0,
            "cell_m": 0.05,
            "cap_m": 1.0,
            "free_space": True,
            "unmatched": "observed",
        },
        "map_entropy_slam": round(mean_map_entropy(cloud(result.slam_poses)), 3),
        "map_entropy_odometry": round(mean_map_entropy(cloud(result.odom_poses)), 3),
        "settings": {k: v for k, v in asdict(ScanSlamSettings()).items() if k != "match"},
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary

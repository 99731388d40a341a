"""``navgym demo`` (``make demo``): the SLAM tour on the default world and its report folder.

Drives the scripted exploration tour through ``EKFNav`` for ``--minutes`` of simulated time, then writes
``trajectories.png``, ``landmarks.png``, ``map.png`` + ``map.pgm``/``map.yaml``, ``nees.png``,
``last_frame.png``, TUM trajectories (``gt.tum``, ``slam.tum``, ``odom.tum``) and ``report.md`` with the
ATE table (SLAM against odometry) and the counts: the design document's chapter 7.1 / 7.3 material.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from navgym.constants import LIDAR_SCAN_PERIOD_S
from navgym.eval.metrics import chi2_band
from navgym.eval.plots import plot_landmarks, plot_map, plot_nees, plot_trajectories
from navgym.eval.slam_eval import TourLog, TourScore, run_tour, score_tour
from navgym.eval.trajectory_io import write_tum

log = logging.getLogger(__name__)

__all__ = ["run", "write_report"]


def run(args: argparse.Namespace) -> int:
    """Entry point of ``navgym demo``: ``args.out``, ``args.world``, ``args.backend``, ``args.seed``,
    ``args.minutes``. Returns 0 (the report is written even when a check fails; it says so)."""
    from tqdm import tqdm

    out = Path(args.out)
    minutes = float(args.minutes)
    if not (np.isfinite(minutes) and minutes > 0):
        raise ValueError(f"--minutes must be > 0, got {args.minutes}")
    n_steps = round(minutes * 60.0 / LIDAR_SCAN_PERIOD_S)
    with tqdm(total=n_steps, unit="step", desc=f"SLAM tour ({args.backend}, {args.world})") as bar:
        tour = run_tour(
            int(args.seed),
            minutes,
            backend=args.backend,
            world=args.world,
            progress=bar.update,
            close=False,
            render_mode="rgb_array",
        )
    try:
        score = score_tour(tour)
        write_report(out, tour, score, backend=args.backend, seed=int(args.seed))
    finally:
        tour.env.close()
    log.info("report written to %s (ATE SLAM %.4f m, odometry %.3f m)", out, score.ate_slam_m, score.ate_odom_m)
    return 0


def write_report(out: Path, tour: TourLog, score: TourScore, *, backend: str, seed: int) -> None:
    """All figures, the map pair, the TUM files and ``report.md`` for one scored tour."""
    from navgym.slam.map_io import save_map

    out.mkdir(parents=True, exist_ok=True)
    env, world = tour.env, tour.world
    slam = env.get_wrapper_attr("slam")
    grid = env.get_wrapper_attr("occupancy_grid")
    lm, lm_cov = env.get_wrapper_attr("landmarks"), env.get_wrapper_attr("landmark_covs")
    plot_trajectories(
        out / "trajectories.png",
        tour.gt,
        tour.odom,
        tour.est,
        tour.est_cov,
        world=world,
        title=f"{world.name}: {tour.stamps_s[-1] / 60:.1f} min, {tour.distance_m:.0f} m driven",
    )
    plot_landmarks(
        out / "landmarks.png",
        lm,
        lm_cov,
        world=world,
        title=f"{len(lm)} estimated landmarks over the {len(world.cylinders)} true pillars",
    )
    plot_map(
        out / "map.png",
        grid,
        world=world,
        traj=tour.est,
        landmarks=lm,
        title=f"Occupancy grid from the SLAM pose: occupied IoU {score.map.iou_occupied:.2f}",
    )
    plot_nees(out / "nees.png", tour.stamps_s, tour.nees, chi2_band(3, 1), average=score.anees)
    save_map(grid, out / "map.yaml")
    for name, traj in (("gt", tour.gt), ("slam", tour.est), ("odom", tour.odom)):
        write_tum(out / f"{name}.tum", tour.stamps_s, traj)
    frame = env.render()
    if frame is not None:
        from matplotlib.image import imsave

        imsave(out / "last_frame.png", frame)
    (out / "report.md").write_text(_report_md(tour, score, slam, lm, lm_cov, backend=backend, seed=seed))


def _report_md(
    tour: TourLog, score: TourScore, slam: object, lm: np.ndarray, lm_cov: np.ndarray, *, backend: str, seed: int
) -> str:
    s, m = score, score.map
    nis_band = chi2_band(2, 1)
    ratio = s.ate_odom_m / s.ate_slam_m if s.ate_slam_m > 0 else float("inf")
    lines = [
        f"# EKF-SLAM demo: {tour.world.name}",
        "",
        f"Backend `{backend}`, seed {seed}, {tour.steps} steps of {LIDAR_SCAN_PERIOD_S} s "
        f"({tour.stamps_s[-1] / 60:.2f} simulated minutes), {tour.distance_m:.1f} m driven, "
        f"{tour.waypoints_reached} tour waypoints reached, collision: {'yes' if tour.collided else 'no'}. "
        "The tour follower steers from the estimated pose only; the map is built from the SLAM pose.",
        "",
        "## Absolute trajectory error (chapter 7.3)",
        "",
        "| pose source | ATE RMSE, SE(2)-aligned [m] | ATE RMSE, unaligned [m] | RPE over 1 s [m] | final drift [m] |",
        "|---|---|---|---|---|",
        f"| EKF-SLAM | {s.ate_slam_m:.4f} | {s.ate_slam_unaligned_m:.4f} | {s.rpe_slam_m:.4f} | {s.drift_slam_m:.4f} |",
        f"| odometry only | {s.ate_odom_m:.4f} | {s.ate_odom_unaligned_m:.4f} | {s.rpe_odom_m:.4f} | "
        f"{s.drift_odom_m:.4f} ({s.drift_odom_pct:.1f} % of the distance) |",
        "",
        f"SLAM's aligned ATE is **{ratio:.0f}x** lower than odometry's. Unaligned errors are meaningful too: "
        "the filter starts at the known start pose in the shared world frame.",
        "",
        "## Filter consistency",
        "",
        f"- average pose NEES {s.anees:.2f} (3 dof; expected 3, one-sample 95 % band "
        f"{chi2_band(3, 1)[0]:.2f}-{chi2_band(3, 1)[1]:.2f}); see `nees.png`",
        f"- average NIS {s.anis:.2f} over {s.n_nis} landmark updates (2 dof; expected 2, one-sample band "
        f"{nis_band[0]:.2f}-{nis_band[1]:.2f})",
        "",
        "## Counts",
        "",
        "| landmarks | matched to pillars | duplicates | spurious | landmark RMSE [m] | associated | new | rejected |",
        "|---|---|---|---|---|---|---|---|",
        f"| {s.landmarks} | {s.landmarks_matched} / {len(tour.world.cylinders)} | {s.duplicates} | {s.spurious} | "
        f"{s.landmark_rmse_m:.4f} | {slam.total_associated} | {slam.total_new} | {slam.total_rejected} |",  # type: ignore[attr-defined]
        "",
        "| # | x [m] | y [m] | 3σ semi-major axis [cm] |",
        "|---|---|---|---|",
    ]
    for i, (p, c) in enumerate(zip(lm, lm_cov, strict=True)):
        lines.append(f"| {i} | {p[0]:+.3f} | {p[1]:+.3f} | {300 * np.sqrt(np.linalg.eigvalsh(c)[-1]):.1f} |")
    lines += [
        "",
        "## Occupancy map quality (against the world's ground-truth raster, 0.05 m cells)",
        "",
        "| class | IoU | precision | recall |",
        "|---|---|---|---|",
        f"| occupied | {m.iou_occupied:.3f} | {m.precision_occupied:.3f} | {m.recall_occupied:.3f} |",
        f"| free | {m.iou_free:.3f} | {m.precision_free:.3f} | {m.recall_free:.3f} |",
        "",
        f"{100 * m.coverage_free:.1f} % of the reachable free space was observed. Scored on what the robot can "
        "see: the free space connected to the start and the obstacle-surface cells bordering it.",
        "",
        "Files: `trajectories.png`, `landmarks.png`, `map.png`, `map.pgm` + `map.yaml` (map_server), `nees.png`, "
        "`last_frame.png`, `gt.tum` / `slam.tum` / `odom.tum` (TUM format, e.g. `evo_ape tum gt.tum slam.tum -a`).",
        "",
    ]
    return "\n".join(lines)

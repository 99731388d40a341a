"""``navgym demo`` (``make demo``): SLAM and navigation on the default world, and its report folder.

1. The SLAM tour: the scripted exploration tour through ``EKFNav`` for ``--minutes`` of simulated time;
   writes ``trajectories.png``, ``landmarks.png``, ``map.png`` + ``map.pgm``/``map.yaml``, ``nees.png``,
   ``last_frame.png`` and TUM trajectories (``gt.tum``, ``slam.tum``, ``odom.tum``).
2. Navigation: in the same env, on the same live SLAM map, the planner agent visits a fixed sequence of
   goals (:mod:`navgym.eval.demo_navigation`); writes ``navigation.png`` and the per-goal table.
3. The planner comparison (A*, Dijkstra, RRT) on the tour's own ``map.yaml`` and on seeded random maps
   (:func:`navgym.eval.planner_compare.compare`); writes ``planners.png``, ``planners.md``/``.csv``.

``report.md`` gathers the ATE table, the filter consistency, the counts, the map quality, the per-goal
table and the planner table: the design document's chapter 7.1 / 7.3 material.

``mcap``: the tour and the goal sequence are also recorded as one rosbag2/MCAP
(:mod:`navgym.eval.ros_export`); it appears at that path only when both finished, and the report names it.
"""

from __future__ import annotations

import logging
from contextlib import nullcontext
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from navgym.constants import LIDAR_SCAN_PERIOD_S
from navgym.eval.demo_navigation import demo_goals, goal_table, navigation_figure, run_goal_sequence
from navgym.eval.episode import EpisodeRecord, env_id_for
from navgym.eval.metrics import chi2_band
from navgym.eval.navigation import summarize_navigation
from navgym.eval.plots import plot_landmarks, plot_map, plot_nees, plot_trajectories
from navgym.eval.slam_eval import TourLog, TourScore, run_tour, score_tour
from navgym.eval.trajectory_io import write_tum

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_PLANNER_PAIRS", "MAX_STEPS_PER_GOAL", "run_demo", "write_report"]

DEFAULT_PLANNER_PAIRS = 50  # start-goal pairs per map family: the issue's (and Nav2's) protocol
MAX_STEPS_PER_GOAL = 600  # 120 s per goal, the time limit of the EKFNav-v0 registration


def run_demo(
    out: str | Path,
    *,
    world: str = "turtlebot3_world",
    backend: str = "pybullet",
    seed: int = 0,
    minutes: float = 5.0,
    goals: int | None = None,
    planner_pairs: int = DEFAULT_PLANNER_PAIRS,
    progress: bool = True,
    mcap: str | Path | None = None,
) -> Path:
    """``navgym demo``: the SLAM tour of ``minutes`` simulated minutes, ``goals`` of the world's demo goals
    (None: all) and the planner comparison with ``planner_pairs`` pairs per map (0 skips it); returns the
    path of ``report.md`` (written even when a check fails; it says so). ``mcap``: also record the tour and
    the goals as a rosbag2/MCAP folder there (a new path; the bag appears only if both finish). Every
    argument, and that ``out`` is a writable folder, is checked before the tour starts."""
    from tqdm import tqdm

    from navgym.eval.outputs import writable_dir
    from navgym.eval.warmup import warm_up_kernels

    if not (np.isfinite(minutes) and minutes > 0):
        raise ValueError(f"minutes must be finite and > 0, got {minutes}")
    if planner_pairs < 0:
        raise ValueError(f"planner_pairs must be >= 0 (0 skips the comparison), got {planner_pairs}")
    env_id_for(backend)
    goal_xy = demo_goals(world, goals)
    out_dir = writable_dir(out)
    warm_up_kernels()  # every kernel a plan time includes is compiled before the first timed plan
    n_steps = round(minutes * 60.0 / LIDAR_SCAN_PERIOD_S)
    total = n_steps + len(goal_xy) * MAX_STEPS_PER_GOAL  # each goal fills its budget when it ends
    bag = _open_bag(mcap)  # before the tour: an existing path fails here
    with (
        bag if bag is not None else nullcontext(),  # finished on success, deleted on any error
        tqdm(total=total, unit="step", desc=f"SLAM tour ({backend}, {world})", disable=not progress) as bar,
    ):
        wrap = None if bag is None else partial(_record_wrapper(), recorder=bag)
        tour = run_tour(
            seed,
            minutes,
            backend=backend,
            world=world,
            progress=bar.update,
            close=False,
            render_mode="rgb_array",
            wrap=wrap,
        )
        try:
            score = score_tour(tour)
            slam_md = write_report(out_dir, tour, score, backend=backend, seed=seed)  # at the tour's end
            bar.set_description(f"navigation: {len(goal_xy)} goals")
            nav = run_goal_sequence(
                tour.env,
                goal_xy,
                max_steps_per_goal=MAX_STEPS_PER_GOAL,
                progress=bar.update,
                recorder=tour.env if bag is not None else None,
            )
            grid = tour.env.get_wrapper_attr("occupancy_grid")
            navigation_figure(out_dir / "navigation.png", nav, goal_xy, world=tour.world, grid=grid)
        finally:
            tour.env.close()
    planners = _planner_comparison(out_dir, planner_pairs, seed, progress)
    md = [slam_md, _navigation_md(nav, len(goal_xy))]
    if planners is not None:
        md.append(_planners_md(planners, planner_pairs))
    if bag is not None:
        md.append(bag_md(bag))
    report = out_dir / "report.md"
    report.write_text("\n".join([*md, _files_md(navigation=True, planners=planners is not None)]))
    log.info(
        "report written to %s (ATE SLAM %.4f m, odometry %.3f m; %d/%d goals reached)",
        out_dir,
        score.ate_slam_m,
        score.ate_odom_m,
        sum(r.success for r in nav),
        len(goal_xy),
    )
    return report


def _open_bag(mcap: str | Path | None) -> Any:
    """A new :class:`~navgym.eval.ros_export.RosbagRecorder` at ``mcap`` (None: no bag)."""
    if mcap is None:
        return None
    from navgym.eval.ros_export import RosbagRecorder

    return RosbagRecorder(mcap)


def _record_wrapper() -> Any:
    from navgym.eval.ros_record import RosbagRecordWrapper

    return RosbagRecordWrapper


def bag_md(bag: Any) -> str:
    """The report's section naming a finished bag (path, storage, message counts per topic)."""
    counts = ", ".join(f"`{k}` {v}" for k, v in bag.counts.items() if v)
    return "\n".join(
        [
            "## ROS 2 bag",
            "",
            f"The run is recorded in `{bag.path}` (rosbag2, REP-105 frames; open it in Foxglove or RViz, or "
            f"`ros2 bag info {bag.path}`): {counts} messages.",
            "",
        ]
    )


def _planner_comparison(out: Path, pairs: int, seed: int, progress: bool) -> str | None:
    """The planner comparison on the tour's ``map.yaml``: its markdown table, or a line saying why not."""
    if pairs == 0:
        return None
    from navgym.eval.planner_compare import compare, markdown_table

    try:
        rows = compare(out, pairs, seed, map_yaml=out / "map.yaml", progress=progress)
    except ValueError as e:  # e.g. a map too small to hold the pairs 1 m apart (very short tours)
        log.warning("planner comparison skipped: %s", e)
        return f"Skipped: {e}"
    return markdown_table(rows)


def write_report(out: Path, tour: TourLog, score: TourScore, *, backend: str, seed: int) -> str:
    """All SLAM figures, the map pair, the TUM files and ``report.md`` for one scored tour (its env open and
    still at the tour's end); returns the report's SLAM sections (markdown) for :func:`run` to extend."""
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
    md = _report_md(tour, score, slam, lm, lm_cov, backend=backend, seed=seed)
    (out / "report.md").write_text("\n".join([md, _files_md(navigation=False, planners=False)]))
    return md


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
    ]
    return "\n".join(lines)


def _navigation_md(nav: list[EpisodeRecord], n_goals: int) -> str:
    ok = sum(r.success for r in nav)
    lines = [
        "",
        "## Navigation on the SLAM map (chapter 7.1)",
        "",
        f"After the tour, in the same env and on the same live map, the A* planner agent visits {n_goals} goals "
        "in order: each goal is an episode started with `reset(options={'keep_map': True, 'goal': ...})`, so the "
        "filter, the landmarks and the grid carry over and the robot starts where the previous leg ended. The "
        "agent sees only the SLAM pose, the scan and the map; ground truth scores the legs. See `navigation.png`.",
        "",
        goal_table(nav),
        "",
    ]
    if nav:
        s = summarize_navigation(nav)
        lines.append(
            f"**{ok} / {n_goals} goals reached**, {sum(r.collision for r in nav)} collision(s), mean SPL "
            f"{s['spl']:.3f}, {sum(r.path_length_m for r in nav):.1f} m in {sum(r.time_s for r in nav):.1f} s; "
            f"planning time over all {sum(r.n_plans for r in nav)} calls: median {s['plan_time_median_ms']:.1f} ms, "
            f"p95 {s['plan_time_p95_ms']:.1f} ms."
        )
    if len(nav) < n_goals:
        lines.append(f"Goals {len(nav) + 1}..{n_goals} were not attempted: a collision ends the sequence.")
    lines += [
        "",
        "Reached: within the env's 0.2 m success radius (ground truth) without collision. Driven: the true path "
        "length. Shortest: Dijkstra on the world's ground-truth raster inflated by the robot radius, shortcut to "
        "near the any-angle geodesic; the driven length can be up to the 0.2 m success radius shorter. SPL "
        "(Anderson et al. 2018) = S * shortest / max(driven, shortest). Time: simulated, 0.2 s per step.",
        "",
    ]
    return "\n".join(lines)


def _planners_md(table: str, pairs: int) -> str:
    return "\n".join(
        [
            "## Planner comparison on the SLAM map (chapter 7.3)",
            "",
            f"A*, Dijkstra and RRT on the tour's `map.yaml` (`slam_map`: unknown cells are obstacles) and on seeded "
            f"random maps at 10/15/20 % obstacle density, {pairs} start-goal pairs per map family (fixed seed, "
            "Nav2's protocol); `length / A*` is the mean ratio over the pairs both solved. See `planners.png`, "
            "`planners.csv` and `planners_trials.csv`.",
            "",
            table,
            "",
        ]
    )


def _files_md(*, navigation: bool, planners: bool) -> str:
    files = (
        "Files: `trajectories.png`, `landmarks.png`, `map.png`, `map.pgm` + `map.yaml` (map_server, the map at the "
        "tour's end), `nees.png`, `last_frame.png`, `gt.tum` / `slam.tum` / `odom.tum` (TUM format, e.g. "
        "`evo_ape tum gt.tum slam.tum -a`)"
    )
    if navigation:
        files += ", `navigation.png`"
    if planners:
        files += ", `planners.png`, `planners.md`, `planners.csv`, `planners_trials.csv`"
    return files + ".\n"

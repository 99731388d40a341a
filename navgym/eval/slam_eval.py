"""Run the scripted tour through ``EKFNav`` and score SLAM against ground truth (issue 4's checks).

``run_tour`` drives one seeded tour and logs every step; ``score_tour`` turns a log into the metrics
of :mod:`navgym.eval.metrics`; ``evaluate_slam`` does both over many seeds and checks the acceptance
criteria (ATE, ATE ratio to odometry, ANEES band, landmark count, occupied IoU).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from contextlib import ExitStack, closing
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_SCAN_PERIOD_S
from navgym.eval.metrics import (
    MapScore,
    anees,
    ate,
    chi2_band,
    final_drift,
    landmark_score,
    map_quality,
    rpe,
)
from navgym.eval.tour import WaypointFollower, tour_goal, tour_waypoints
from navgym.geometry import FloatArray

if TYPE_CHECKING:
    from navgym.robot.backend import RobotBackend
    from navgym.worlds import World

log = logging.getLogger(__name__)

__all__ = ["SlamEvaluation", "TourLog", "TourScore", "evaluate_slam", "run_tour", "score_tour", "true_world"]


@dataclass
class TourLog:
    """Per-step records of one tour (index 0 = after reset)."""

    world: Any
    stamps_s: FloatArray
    gt: FloatArray  # (N, 3)
    est: FloatArray
    odom: FloatArray
    est_cov: FloatArray  # (N, 3, 3)
    nees: FloatArray  # (N,)
    nis: FloatArray  # all NIS values of the run
    steps: int
    collided: bool
    waypoints_reached: int
    distance_m: float
    env: Any = field(repr=False, default=None)  # the (open) wrapper, for the map and landmarks
    lost: NDArray[np.bool_] | None = None  # (N,) the pipeline's lost flag after each step
    relocalisations: int = 0  # steps whose pose sources include "relocalisation"
    scan_match_updates: int = 0  # steps whose pose sources include "scan_match"
    ended: str = "time"  # "time" (ran its minutes), "collision", "goal" (drifted onto the env's goal), "truncated"


def run_tour(
    seed: int,
    minutes: float = 5.0,
    *,
    backend: str | RobotBackend = "kinematic",
    world: str = "turtlebot3_world",
    progress: Callable[[int], None] | None = None,
    close: bool = True,
    wrap: Callable[[Any], Any] | None = None,
    **env_kwargs: Any,
) -> TourLog:
    """Drive the waypoint tour of ``world`` for ``minutes`` of simulated time from the world's default
    start; the follower sees only ``obs["pose"]`` (the estimate). ``backend`` and ``env_kwargs`` go to
    ``make_ekf_nav``; ``wrap(env)`` (e.g. a rosbag recorder) wraps the env before the tour resets it.
    The env is closed on any error; on success only when ``close``."""
    from navgym.envs.slam_wrapper import make_ekf_nav  # the env stack is imported only when a tour runs

    if not (np.isfinite(minutes) and minutes > 0):
        raise ValueError(f"minutes must be finite and > 0, got {minutes}")
    env = make_ekf_nav(backend=backend, world=world, **env_kwargs)
    try:
        env = env if wrap is None else wrap(env)
        out = _drive_tour(env, seed, minutes, world, progress)
    except BaseException:
        env.close()  # an error anywhere in the tour must not leak the env (and its PyBullet client)
        raise
    if close:
        env.close()
    return out


def _drive_tour(env: Any, seed: int, minutes: float, world: str, progress: Callable[[int], None] | None) -> TourLog:
    w = env.get_wrapper_attr("world")
    start = tuple(w.default_start)
    obs, info = env.reset(seed=seed, options={"start": start, "goal": tour_goal(world, w)})
    follower = WaypointFollower(tour_waypoints(world))
    follower.reset(obs["pose"])
    n_steps = round(minutes * 60.0 / LIDAR_SCAN_PERIOD_S)
    rec: dict[str, list[Any]] = {k: [] for k in ("t", "gt", "est", "odom", "cov", "nees", "lost", "src")}
    nis: list[float] = []

    def log_step(i: dict[str, Any]) -> None:
        rec["t"].append(i["stamp_s"])
        rec["gt"].append(i["pose_true"])
        rec["est"].append(i["pose_est"])
        rec["odom"].append(i["pose_odom"])
        rec["cov"].append(i["pose_est_cov"])
        rec["nees"].append(i.get("nees", np.nan))
        rec["lost"].append(bool(i.get("lost", False)))
        rec["src"].append(tuple(i.get("pose_sources", ())))
        nis.extend(i["nis"])

    log_step(info)
    collided = False
    ended = "time"
    for _ in range(n_steps):
        obs, _, terminated, truncated, info = env.step(follower.act(obs["pose"]))
        log_step(info)
        if progress is not None:
            progress(1)
        if terminated or truncated:
            collided = bool(info["collision"])
            ended = "collision" if collided else ("goal" if info.get("is_success") else "truncated")
            log.warning("tour seed %d ended early at t=%.1f s (collision=%s)", seed, info["stamp_s"], collided)
            break
    gt = np.array(rec["gt"])
    return TourLog(
        world=w,
        stamps_s=np.array(rec["t"]) - rec["t"][0],
        gt=gt,
        est=np.array(rec["est"]),
        odom=np.array(rec["odom"]),
        est_cov=np.array(rec["cov"]),
        nees=np.array(rec["nees"], dtype=np.float64),
        nis=np.array(nis, dtype=np.float64),
        steps=len(rec["t"]) - 1,
        collided=collided,
        waypoints_reached=follower.reached,
        distance_m=float(np.sum(np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1))),
        env=env,
        lost=np.array(rec["lost"], dtype=bool),
        relocalisations=sum("relocalisation" in s for s in rec["src"]),
        scan_match_updates=sum("scan_match" in s for s in rec["src"]),
        ended=ended,
    )


@dataclass(frozen=True)
class TourScore:
    """Metrics of one tour (see :mod:`navgym.eval.metrics`)."""

    ate_slam_m: float  # RMSE after SE(2) alignment
    ate_odom_m: float
    ate_slam_unaligned_m: float
    ate_odom_unaligned_m: float
    rpe_slam_m: float  # over 5 steps (1 s)
    rpe_odom_m: float
    drift_slam_m: float
    drift_odom_m: float
    drift_odom_pct: float
    anees: float
    anis: float
    n_nis: int
    true_landmarks: int
    landmarks: int  # confirmed
    landmarks_matched: int
    duplicates: int
    spurious: int
    landmark_rmse_m: float
    map: MapScore
    distance_m: float
    collided: bool


def true_world(env: Any) -> World:
    """The world as the simulator drew it this episode (pillar radii per the sensing profile): the
    backend's ``world_true``. GROUND TRUTH, for scoring only; a backend without one (the real robot)
    cannot be scored against a world."""
    backend = env.get_wrapper_attr("backend")
    try:
        return backend.world_true  # type: ignore[no-any-return]
    except AttributeError as e:
        raise ValueError(f"scoring needs a simulated backend with world_true, got {type(backend).__name__}") from e


def score_tour(tour: TourLog) -> TourScore:
    """All metrics of one tour; needs ``tour.env`` (the wrapper) for the map and landmarks. Landmarks and
    the map are scored against the episode's true world (:func:`true_world`), not the nominal one."""
    wrapper = tour.env
    truth = true_world(wrapper)
    lm = landmark_score(wrapper.get_wrapper_attr("landmarks"), truth.cylinders[:, :2])
    mq = map_quality(wrapper.get_wrapper_attr("occupancy_grid"), truth, (float(tour.gt[0, 0]), float(tour.gt[0, 1])))
    a_s, a_o = ate(tour.est, tour.gt), ate(tour.odom, tour.gt)
    return TourScore(
        ate_slam_m=a_s.rmse_m,
        ate_odom_m=a_o.rmse_m,
        ate_slam_unaligned_m=ate(tour.est, tour.gt, align=False).rmse_m,
        ate_odom_unaligned_m=ate(tour.odom, tour.gt, align=False).rmse_m,
        rpe_slam_m=rpe(tour.est, tour.gt, delta=5)[0],
        rpe_odom_m=rpe(tour.odom, tour.gt, delta=5)[0],
        drift_slam_m=final_drift(tour.est, tour.gt)[0],
        drift_odom_m=final_drift(tour.odom, tour.gt)[0],
        drift_odom_pct=final_drift(tour.odom, tour.gt)[1],
        anees=anees(tour.nees),
        anis=anees(tour.nis),
        n_nis=int(np.sum(np.isfinite(tour.nis))),
        true_landmarks=len(truth.cylinders),
        landmarks=len(wrapper.get_wrapper_attr("landmarks")),
        landmarks_matched=lm.matched,
        duplicates=lm.duplicates,
        spurious=lm.spurious,
        landmark_rmse_m=lm.rmse_m,
        map=mq,
        distance_m=tour.distance_m,
        collided=tour.collided,
    )


@dataclass(frozen=True)
class SlamEvaluation:
    """Per-seed scores, Monte-Carlo ANEES with its band, and the pass/fail of each criterion."""

    seeds: tuple[int, ...]
    scores: tuple[TourScore, ...]
    anees_mc: float  # NEES averaged over runs and steps
    anees_band: tuple[float, float]  # 95 % band of the mean of len(seeds) chi2(3) samples
    anees_steps_inside: float  # fraction of steps whose across-run ANEES lies in that band
    checks: dict[str, bool]

    @property
    def passed(self) -> bool:
        return all(self.checks.values())

    def table(self) -> str:
        """Markdown table, one row per seed plus the mean."""
        head = (
            "| seed | ATE SLAM [m] | ATE odom [m] | ratio | ANEES | ANIS | landmarks (dup, spur) | "
            "LM RMSE [m] | IoU occ | IoU free | dist [m] | collided |\n|" + "---|" * 12
        )
        rows = [head]
        for seed, s in zip(self.seeds, self.scores, strict=True):
            rows.append(
                f"| {seed} | {s.ate_slam_m:.4f} | {s.ate_odom_m:.3f} | {s.ate_odom_m / s.ate_slam_m:.0f}x | "
                f"{s.anees:.2f} | {s.anis:.2f} | {s.landmarks} ({s.duplicates}, {s.spurious}) | "
                f"{s.landmark_rmse_m:.4f} | {s.map.iou_occupied:.3f} | {s.map.iou_free:.3f} | {s.distance_m:.1f} | "
                f"{s.collided} |"
            )
        m = {k: float(np.mean([getattr(s, k) for s in self.scores])) for k in ("ate_slam_m", "ate_odom_m", "anis")}
        iou = float(np.mean([s.map.iou_occupied for s in self.scores]))
        rows.append(
            f"| mean | {m['ate_slam_m']:.4f} | {m['ate_odom_m']:.3f} | {m['ate_odom_m'] / m['ate_slam_m']:.0f}x | "
            f"{self.anees_mc:.2f} (band {self.anees_band[0]:.2f}-{self.anees_band[1]:.2f}) | {m['anis']:.2f} | | | "
            f"{iou:.3f} | | | |"
        )
        return "\n".join(rows)


def evaluate_slam(
    seeds: Sequence[int] = tuple(range(10)),
    minutes: float = 5.0,
    backend: str | RobotBackend = "pybullet",
    *,
    world: str = "turtlebot3_world",
    progress: bool = False,
    **env_kwargs: Any,
) -> SlamEvaluation:
    """The issue-4 acceptance run: one tour per seed, default noise. Criteria: every seed's SLAM ATE
    <= 0.05 m and <= 1/5 of odometry's; Monte-Carlo ANEES inside the 95 % chi-square band; all true
    landmarks found with no duplicate and no spurious one; occupied-cell IoU >= 0.7; no collision."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("seeds must not be empty")
    scores, nees_runs = [], []
    with ExitStack() as stack:  # the progress bar and each tour's env are closed on every path
        bar = None
        if progress:
            from tqdm import tqdm

            total = len(seeds) * round(minutes * 60 / LIDAR_SCAN_PERIOD_S)
            bar = stack.enter_context(tqdm(total=total, unit="step", desc="SLAM eval"))
        for seed in seeds:
            tour = run_tour(
                seed,
                minutes,
                backend=backend,
                world=world,
                close=False,
                progress=bar.update if bar is not None else None,
                **env_kwargs,
            )
            with closing(tour.env):
                scores.append(score_tour(tour))
            nees_runs.append(tour.nees)
            log.info("seed %d: %s", seed, scores[-1])
    n = min(len(v) for v in nees_runs)
    mat = np.array([v[:n] for v in nees_runs])  # (runs, steps)
    full = np.all(np.isfinite(mat), axis=0)  # steps where every run has a defined NEES
    per_step = mat[:, full].mean(axis=0)  # Monte-Carlo ANEES per step (Bar-Shalom)
    band = chi2_band(3, len(seeds))
    inside = float(np.mean((per_step >= band[0]) & (per_step <= band[1]))) if len(per_step) else float("nan")
    mc = anees(mat)
    n_true = len(_world_cylinders(world))
    checks = {
        "ate_slam<=0.05m": all(s.ate_slam_m <= 0.05 for s in scores),
        "ate_ratio>=5": all(s.ate_odom_m >= 5.0 * s.ate_slam_m for s in scores),
        "anees_in_band": band[0] <= mc <= band[1],
        f"{n_true}_landmarks_no_duplicates": all(
            s.landmarks_matched == n_true and s.duplicates == 0 and s.spurious == 0 for s in scores
        ),
        "iou_occupied>=0.7": all(s.map.iou_occupied >= 0.7 for s in scores),
        "no_collision": not any(s.collided for s in scores),
    }
    return SlamEvaluation(seeds, tuple(scores), mc, band, inside, checks)


def _world_cylinders(world: str) -> FloatArray:
    from navgym.worlds import make_world

    return make_world(world).cylinders

"""The planner-following agent: plan on the live SLAM map, follow with regulated pure pursuit, replan.

It acts on ``EKFNav-v0`` through the env API only: the estimated pose from ``obs["pose"]``, the scan
from ``obs["scan"]``/``obs["valid"]``, and the live occupancy grid and goal from the wrapper
(``env.get_wrapper_attr("occupancy_grid")``, ``"goal_xy"``). It never reads ``info["pose_true"]``.

A map given in advance (``given_map=`` / :meth:`PlannerAgent.set_given_map`: an ``OccupancyGrid`` in the
world frame, e.g. a scenario episode's :meth:`~navgym.scenarios.Episode.given_map`) is part of the task, as
Nav2's static layer: every costmap is built on the live map fused with it -- a cell is the given map's
value where the live map never observed it, and the larger occupancy of the two where it did (a static
wall stays an obstacle, an obstacle the lidar sees on the given map's free space is added). So the first
plan already runs around walls the robot has not seen yet. Without it unknown space is explored. The SLAM
does not localise against the given map: when its estimate has drifted so far that no path is left on the
fused map, the agent drops the given map for the rest of the episode (``replan_reasons["given_map_dropped"]``).

Per step (:meth:`PlannerAgent.act`):

1. Build the costmap of the current SLAM map (obstacles = occupancy >= 50, inflated, with a clearance
   gradient), once per map revision. Unknown cells inside a disc around the robot count as free: the
   lidar never sees the cells under the robot, and at the start the whole map is unknown.
2. Replan when there is no path, every ``replan_period_steps``, when the rest of the path crosses a
   blocked cell of the updated map, or when the cross-track error exceeds ``max_cross_track_m``.
   A plan first tries the known map; when that fails it plans through unknown space (optimistic
   exploration toward the goal) instead of giving up.
   Local obstacle layer (``local_check``, as Nav2's local costmap; :mod:`navgym.agents.local_obstacles`):
   the current scan's returns within ``local_horizon_m`` are marked and inflated into every costmap the
   agent plans on, and the next ``local_check_ahead_m`` of the path is checked against the returns ahead
   of the robot: one within reach of the robot's disc (``ROBOT_RADIUS_M + local_contact_margin_m``)
   triggers a replan ("scan_blocked"); if the path is still blocked after it, the robot stops (fails
   closed) instead of driving the path, and replans on the next step. With ``predict_walkers``, moving
   person-sized clusters are tracked from scan to scan (:mod:`navgym.agents.walker_tracker`) and their
   positions over the next ``predict_horizon_s`` are marked too (inflated by a further
   ``walker_mark_radius_m``) and checked like returns; a start inside that swept area is moved to the
   nearest free cell within ``evade_search_radius_m`` (the plan then leads out of the walker's way).
3. Follow the path with :class:`~navgym.control.PurePursuit`, slowing by the clearance the scan shows.
4. Recover when stuck (no progress toward the goal for ``stuck_window_steps``, or an obstacle too close
   ahead): back off if the rear is clear, rotate, replan.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.agents.local_obstacles import (
    local_points,
    mark_points,
    nearest_free_cell,
    path_ahead,
    path_blocked,
    path_gap_m,
    scan_points,
)
from navgym.agents.planner_config import PlannerAgentConfig
from navgym.agents.static_map import StaticMapLayer
from navgym.agents.walker_tracker import WalkerTracker
from navgym.constants import LIDAR_SCAN_PERIOD_S, ROBOT_RADIUS_M
from navgym.control import PurePursuit, project_onto_path
from navgym.planners import Planner, PlanningError, make_planner, path_length
from navgym.planners.costmap import Costmap, CostmapCache, CostmapConfig
from navgym.slam.grid import OccupancyGrid

__all__ = ["PlanRecord", "PlannerAgent", "PlannerAgentConfig", "nearest_free_cell", "path_blocked", "scan_points"]

logger = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PlanRecord:
    """One planning call: when, why, on which map, the result (None when it failed) and its time."""

    step: int
    reason: str
    through_unknown: bool
    path: FloatArray | None
    time_s: float


class PlannerAgent:
    """Plans with ``planner`` ("astar", "dijkstra", "rrt" or any :class:`~navgym.planners.Planner`) on the
    live SLAM map and follows with regulated pure pursuit; see the module docstring for the loop.

    After :meth:`reset`, call :meth:`act` with each observation. ``plan_times_s`` holds the wall time of
    every planning call, ``plans`` every :class:`PlanRecord`, ``replan_reasons`` counts the triggers.
    """

    def __init__(
        self,
        planner: str | Planner = "astar",
        config: PlannerAgentConfig | None = None,
        *,
        given_map: OccupancyGrid | None = None,
        **planner_kw: Any,
    ) -> None:
        self.config = config or PlannerAgentConfig()
        self.planner: Planner = make_planner(planner, **planner_kw) if isinstance(planner, str) else planner
        self.planner_name = planner if isinstance(planner, str) else type(planner).__name__
        self.name = self.planner_name  # label in comparison tables
        self.follower = PurePursuit(self.config.follower)
        cfg = self.config
        self._cm_config = CostmapConfig(
            unknown_traversable=True,
            inflation_radius_m=cfg.inflation_radius_m,
            gradient_radius_m=cfg.gradient_radius_m,
            cost_scaling_per_m=cfg.cost_scaling_per_m,
            gradient_weight=cfg.gradient_weight,
        )
        self._cm_config_known = dataclasses.replace(self._cm_config, unknown_traversable=False)
        self._costmaps = CostmapCache()  # one costmap per map revision
        self._static: StaticMapLayer | None = None
        self.set_given_map(given_map)
        self._env: Any = None
        self.plan_times_s: list[float] = []
        self.plans: list[PlanRecord] = []
        self.replan_reasons: Counter[str] = Counter()
        self.recoveries = 0
        self._reset_state()

    # ------------------------------------------------------------------------------ episode API
    def _reset_state(self) -> None:
        self._static_active = True  # the given map is used until no path is left on it (see _plan)
        self.path: FloatArray | None = None
        self.step_count = 0
        self._last_plan_step = -(10**9)
        self._progress: list[float] = []
        self._recovery: list[tuple[float, float]] = []
        self._rotate_sign = 1.0
        self.last_mode = "idle"
        self.through_unknown = False
        self._local = np.zeros((0, 2))  # this step's scan returns within local_horizon_m, world frame
        self._local_ahead = np.zeros((0, 2))  # those of them ahead of the robot
        self._walkers = np.zeros((0, 2))  # predicted walker centroids over the horizon, world frame
        self.tracker = WalkerTracker(LIDAR_SCAN_PERIOD_S)  # one scan per env step (5 Hz)

    def reset(self, env: Any, obs: dict[str, Any], info: dict[str, Any] | None = None) -> None:
        """Start an episode on ``env`` (anything with ``get_wrapper_attr``); ``info`` is not used."""
        del info  # the agent acts on observations and wrapper attributes only (never ground truth)
        self._env = env
        self.follower.reset()
        self.plan_times_s, self.plans, self.replan_reasons, self.recoveries = [], [], Counter(), 0
        self._reset_state()

    @property
    def given_map(self) -> OccupancyGrid | None:
        """The map given in advance (None: explore the unknown)."""
        return None if self._static is None else self._static.grid

    @property
    def given_map_active(self) -> bool:
        """True while the given map is planned on (False without one, or after :meth:`_plan` dropped it)."""
        return self._static is not None and self._static_active

    def set_given_map(self, grid: OccupancyGrid | None) -> None:
        """Plan on ``grid`` (world frame) fused with the live SLAM map from the next step on; None: live map
        only. TypeError for anything but an ``OccupancyGrid`` or None."""
        self._static = None if grid is None else StaticMapLayer(grid)

    def _goal(self, obs: dict[str, Any]) -> FloatArray:
        try:
            g = self._env.get_wrapper_attr("goal_xy")
        except AttributeError:
            g = obs["goal"]
        return np.asarray(g, dtype=np.float64).reshape(-1)[:2]

    # ------------------------------------------------------------------------------ costmaps + planning
    def _costmap(self, pose: FloatArray, unknown_traversable: bool, *, scan_layer: bool = False) -> Costmap:
        """The costmap of the current SLAM map: one inflation per map revision (``CostmapCache``), shared by
        both variants, since unknown cells are never inflated: through unknown space it is the cached costmap
        itself (clearing unknown cells around the robot changes nothing there), on the known map its free
        cells minus the unknown ones outside the footprint disc. ``scan_layer``: with this step's nearby scan
        returns marked and inflated by ``inflation_radius_m`` (when ``local_check`` is on)."""
        cm = self._map_costmap(pose, unknown_traversable)
        cfg = self.config
        if scan_layer and cfg.local_check:
            cm = mark_points(cm, self._local, cfg.inflation_radius_m)
            cm = mark_points(cm, self._walkers, cfg.inflation_radius_m + cfg.walker_mark_radius_m)
        return cm

    def _base_costmap(self, grid: OccupancyGrid) -> Costmap:
        """The costmap (unknown traversable) of the live grid, fused with the given map when there is one."""
        if self._static is None or not self._static_active:
            return self._costmaps.get(grid, self._cm_config)
        return self._static.costmap(grid, self._cm_config)

    def _map_costmap(self, pose: FloatArray, unknown_traversable: bool) -> Costmap:
        cfg = self.config
        grid = self._env.get_wrapper_attr("occupancy_grid")
        base = self._base_costmap(grid)
        if unknown_traversable:
            return base
        # unknown cells under and around the robot (never seen by the lidar) count as free
        h, w = base.shape
        res, (x0, y0) = base.resolution_m, base.origin_xy
        r_m = cfg.footprint_clear_radius_m
        r0, r1 = max(math.floor((pose[1] - r_m - y0) / res), 0), min(math.floor((pose[1] + r_m - y0) / res) + 1, h)
        c0, c1 = max(math.floor((pose[0] - r_m - x0) / res), 0), min(math.floor((pose[0] + r_m - x0) / res) + 1, w)
        unknown = base.unknown.copy()
        if r0 < r1 and c0 < c1:
            ys = y0 + (np.arange(r0, r1) + 0.5) * res
            xs = x0 + (np.arange(c0, c1) + 0.5) * res
            near = (ys[:, None] - pose[1]) ** 2 + (xs[None, :] - pose[0]) ** 2 <= r_m**2
            unknown[r0:r1, c0:c1] &= ~near
        return dataclasses.replace(base, free=base.free & ~unknown, unknown=unknown, config=self._cm_config_known)

    def _plan_on(self, cm: Costmap, pose: FloatArray, goal: FloatArray) -> FloatArray:
        """Plan on ``cm``; an inflated start/goal is moved to the nearest free cell (raises PlanningError)."""
        start = pose[:2]
        prefix: list[FloatArray] = []
        s_rc = cm.world_to_cell(start)
        if cm.in_bounds(s_rc) and not cm.free[s_rc[0], s_rc[1]]:
            cfg = self.config  # out of a walker's predicted way: search farther
            alt = nearest_free_cell(
                cm, start, cfg.evade_search_radius_m if len(self._walkers) else cfg.start_search_radius_m
            )
            if alt is not None:
                prefix, start = [start.copy()], alt
        g_rc = cm.world_to_cell(goal)
        if cm.in_bounds(g_rc) and not cm.free[g_rc[0], g_rc[1]]:
            alt = nearest_free_cell(cm, goal, self.config.goal_search_radius_m)
            if alt is not None:
                goal = alt
        res = self.planner.plan(cm, start, goal)
        path = np.asarray(res.path, dtype=np.float64)
        if prefix:
            path = np.vstack([np.asarray(prefix), path])
        return path

    def _plan(self, pose: FloatArray, goal: FloatArray, reason: str) -> None:
        """Plan (:meth:`_search`); when no path is left on the given map fused with the live one, drop the
        given map for the rest of the episode and search again: the drifting estimate and the given map
        (world frame) disagree by then (a doorway closes in the fused map), and the live map alone is at
        least consistent with the estimate."""
        t0 = time.perf_counter()
        path, through_unknown = self._search(pose, goal)
        if path is None and self._static is not None and self._static_active:
            logger.info("no path on the given map at step %d: going on with the live map alone", self.step_count)
            self._static_active = False
            self.replan_reasons["given_map_dropped"] += 1
            path, through_unknown = self._search(pose, goal)
        dt = time.perf_counter() - t0
        self.plan_times_s.append(dt)
        self.replan_reasons[reason] += 1
        self.plans.append(PlanRecord(self.step_count, reason, through_unknown, path, dt))
        self._last_plan_step = self.step_count
        if path is not None:
            self.path = path
            self.follower.set_path(path)
            self.through_unknown = through_unknown
        elif self.path is None:
            logger.info("no plan to %s from %s (step %d)", goal, pose[:2], self.step_count)

    def _search(self, pose: FloatArray, goal: FloatArray) -> tuple[FloatArray | None, bool]:
        """Plan on the known map; if that fails, or the path through unknown space is much shorter
        (``explore_shortcut_ratio``), take the path through unknown space (optimistic exploration).
        Returns (path or None, through unknown)."""
        path: FloatArray | None = None
        through_unknown = False
        try:
            path = self._plan_on(self._costmap(pose, False, scan_layer=True), pose, goal)
        except PlanningError as e:
            logger.debug("plan on the known map failed: %s", e)
        if path is None or self.config.explore_shortcut_ratio > 0:
            try:
                explore = self._plan_on(self._costmap(pose, True, scan_layer=True), pose, goal)
                if path is None or self.config.explore_shortcut_ratio * path_length(explore) < path_length(path):
                    path, through_unknown = explore, True
            except PlanningError as e:
                logger.debug("plan through unknown space failed: %s", e)
        return path, through_unknown

    def _replan_reason(self, pose: FloatArray, goal: FloatArray) -> str | None:
        cfg = self.config
        if self.path is None:
            return "no_path"
        if np.hypot(*(self.path[-1] - goal)) > 0.3:
            return "goal_changed"
        if self._scan_blocks_path(pose):
            return "scan_blocked"
        if self.step_count - self._last_plan_step >= cfg.replan_period_steps:
            return "period"
        seg = self.follower.segment_index  # progress index along the current path
        rest = np.vstack([pose[:2], self.path[seg + 1 :]])
        if path_blocked(self._costmap(pose, True), rest, cfg.path_check_skip_m):
            return "blocked"
        if project_onto_path(self.path, pose[:2], seg)[2] > cfg.max_cross_track_m:
            return "deviation"
        return None

    # ------------------------------------------------------------------------------ acting
    def act(self, obs: dict[str, Any]) -> NDArray[np.float32]:
        """One command (v [m/s], omega [rad/s]) as float32 (2,) for ``env.step``."""
        if self._env is None:
            raise RuntimeError("call reset(env, obs, info) before act()")
        cfg = self.config
        pose = np.asarray(obs["pose"], dtype=np.float64).reshape(-1)[:3]
        goal = self._goal(obs)
        self.step_count += 1
        pts = scan_points(obs["scan"], obs["valid"])
        if cfg.local_check:
            self._local = local_points(pose, pts, cfg.local_horizon_m)
            self._local_ahead = local_points(pose, pts[pts[:, 0] > 0], cfg.local_horizon_m)
            if cfg.predict_walkers:
                self.tracker.update(local_points(pose, pts, math.inf))
                self._walkers = self.tracker.predicted(cfg.predict_horizon_s)
        goal_dist = float(np.hypot(*(goal - pose[:2])))
        if goal_dist <= cfg.goal_tolerance_m:
            self.last_mode = "arrived"
            return np.zeros(2, dtype=np.float32)

        if self._recovery:  # finish a recovery manoeuvre first
            v, w = self._recovery.pop(0)
            if not self._recovery:
                self._plan(pose, goal, "recovery")
            self.last_mode = "recovery"
            return np.array([v, w], dtype=np.float32)

        reason = self._replan_reason(pose, goal)
        if reason is not None:
            self._plan(pose, goal, reason)
        if self.path is None:  # nothing to follow yet: turn in place to see more, replan next step
            self.last_mode = "search"
            return np.array([0.0, cfg.rotate_speed_radps], dtype=np.float32)
        if reason == "scan_blocked" and self._scan_blocks_path(pose):  # no way around yet: fail closed
            self.last_mode = "blocked"
            self._note_progress(goal_dist)
            return np.zeros(2, dtype=np.float32)

        clearance = math.inf
        if len(pts):
            clearance = float(np.min(np.linalg.norm(pts, axis=1))) - ROBOT_RADIUS_M
        cmd = self.follower.compute(pose, self.path, clearance_m=clearance)
        v, w = cmd.v_mps, cmd.omega_radps
        self.last_mode = cmd.mode

        self._note_progress(goal_dist)
        stuck = (
            len(self._progress) == cfg.stuck_window_steps
            and self._progress[0] - min(self._progress) < cfg.stuck_progress_m
            and cmd.mode != "arrived"
        )
        blocked_ahead = v > 0 and self._gap_ahead(pts) < cfg.too_close_ahead_m
        if stuck or blocked_ahead:
            self._start_recovery(pts, "stuck" if stuck else "too_close")
            v, w = self._recovery.pop(0) if self._recovery else (0.0, 0.0)
            self.last_mode = "recovery"
        return np.array([v, w], dtype=np.float32)

    def _note_progress(self, goal_dist: float) -> None:
        """Progress monitor: the goal distances of the last ``stuck_window_steps`` steps."""
        self._progress.append(goal_dist)
        if len(self._progress) > self.config.stuck_window_steps:
            self._progress.pop(0)

    def _scan_blocks_path(self, pose: FloatArray) -> bool:
        """True when a scan return ahead of the robot lies within reach of its disc somewhere on the next
        ``local_check_ahead_m`` of the path (False without a path or with ``local_check`` off)."""
        cfg = self.config
        if not cfg.local_check or self.path is None or len(self._local_ahead) + len(self._walkers) == 0:
            return False
        seg = self.follower.segment_index
        ahead = path_ahead(pose[:2], self.path[seg + 1 :], cfg.local_check_ahead_m)
        reach = ROBOT_RADIUS_M + cfg.local_contact_margin_m
        for pts, limit in ((self._local_ahead, reach), (self._walkers, reach + cfg.walker_mark_radius_m)):
            # blocked: the path comes within reach, and closer than the robot is now (a path that leads out
            # of a walker's predicted way, or away from a return already near, is the way to take)
            gap = path_gap_m(ahead[1:], pts)
            if gap < limit and gap < path_gap_m(ahead[:1], pts) - 0.02:
                return True
        return False

    def _gap_ahead(self, pts: FloatArray) -> float:
        """Free distance in front of the robot's disc within its width (inf when nothing is there)."""
        if len(pts) == 0:
            return math.inf
        ahead = pts[(pts[:, 0] > 0) & (np.abs(pts[:, 1]) < ROBOT_RADIUS_M)]
        if len(ahead) == 0:
            return math.inf
        return float(np.min(ahead[:, 0] - np.sqrt(np.maximum(ROBOT_RADIUS_M**2 - ahead[:, 1] ** 2, 0.0))))

    def _start_recovery(self, pts: FloatArray, why: str) -> None:
        """Back off (when the rear is clear), then rotate away from the nearest obstacle; replan at the end."""
        cfg = self.config
        self.recoveries += 1
        self.replan_reasons[f"recovery_{why}"] += 1
        logger.debug("recovery (%s) at step %d", why, self.step_count)
        rear = pts[(pts[:, 0] < 0) & (np.abs(pts[:, 1]) < ROBOT_RADIUS_M + 0.03)] if len(pts) else pts
        rear_gap = float(np.min(-rear[:, 0])) - ROBOT_RADIUS_M if len(rear) else math.inf
        steps: list[tuple[float, float]] = []
        if rear_gap > cfg.backoff_speed_mps * 0.2 * cfg.backoff_steps + 0.05:
            steps += [(-cfg.backoff_speed_mps, 0.0)] * cfg.backoff_steps
        if len(pts):
            nearest = pts[int(np.argmin(np.linalg.norm(pts, axis=1)))]
            self._rotate_sign = -1.0 if math.atan2(nearest[1], nearest[0]) > 0 else 1.0
        steps += [(0.0, self._rotate_sign * cfg.rotate_speed_radps)] * cfg.rotate_steps
        self._recovery = steps or [(0.0, 0.0)]
        self._progress.clear()
        self.path = None if why == "stuck" else self.path

"""PlannerAgentConfig: every tuning knob of :class:`~navgym.agents.planner_agent.PlannerAgent` in one frozen,
validated settings object (split from ``planner_agent.py``, which re-exports it)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from navgym.checks import check_fields, finite_nonnegative, finite_positive
from navgym.constants import ROBOT_RADIUS_M
from navgym.control import PurePursuitConfig

__all__ = ["PlannerAgentConfig"]


def _whole(v: object) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


@dataclass(frozen=True, slots=True)
class PlannerAgentConfig:
    """Tuning of :class:`PlannerAgent` (distances in metres, periods in env steps of 0.2 s)."""

    inflation_radius_m: float = ROBOT_RADIUS_M + 0.055  # robot radius plus a margin for SLAM pose error
    gradient_radius_m: float = 0.25  # Nav2-style cost gradient beyond the inflation: keeps clearance
    cost_scaling_per_m: float = 8.0
    gradient_weight: float = 2.0
    footprint_clear_radius_m: float = 0.3  # unknown cells this close to the robot are treated as free
    replan_period_steps: int = 10
    max_cross_track_m: float = 0.2
    path_check_skip_m: float = 0.15  # the blocked-path check ignores the path's first stretch
    goal_tolerance_m: float = 0.08  # stop here (the env's success radius is larger)
    start_search_radius_m: float = 0.4  # an inflated start is moved to the nearest free cell within this
    goal_search_radius_m: float = 0.15  # an inflated goal likewise (the env's success radius is 0.2 m)
    explore_shortcut_ratio: float = 1.25  # take the path through unknown space if the known one is this much longer
    stuck_window_steps: int = 30
    stuck_progress_m: float = 0.05
    too_close_ahead_m: float = 0.05  # free gap [m] in front of the robot's disc that triggers recovery
    backoff_steps: int = 4
    backoff_speed_mps: float = 0.08
    rotate_steps: int = 6
    rotate_speed_radps: float = 1.0
    local_check: bool = True  # the scan layer (module docstring); False: plan on the map alone
    local_horizon_m: float = 1.5  # scan returns this close to the robot are marked into the costmaps
    local_check_ahead_m: float = 1.0  # path stretch checked against the scan each step
    local_contact_margin_m: float = 0.03  # a return this close to the robot's disc on the path blocks it
    predict_walkers: bool = False  # track moving clusters and mark where they will be (with local_check)
    predict_horizon_s: float = 2.0
    walker_mark_radius_m: float = 0.3  # a walker's body around the centroid of the returns the lidar sees
    evade_search_radius_m: float = 0.8  # start search radius when walkers' predicted positions block it
    follower: PurePursuitConfig = field(default_factory=PurePursuitConfig)

    def __post_init__(self) -> None:
        nonnegative = (
            "inflation_radius_m",
            "gradient_radius_m",
            "cost_scaling_per_m",
            "gradient_weight",
            "footprint_clear_radius_m",
            "path_check_skip_m",
            "start_search_radius_m",
            "goal_search_radius_m",
            "explore_shortcut_ratio",
            "too_close_ahead_m",
            "local_contact_margin_m",
            "predict_horizon_s",
            "walker_mark_radius_m",
            "evade_search_radius_m",
        )
        check_fields(self, nonnegative, finite_nonnegative, "finite and >= 0")
        positive = (
            "max_cross_track_m",
            "goal_tolerance_m",
            "stuck_progress_m",
            "backoff_speed_mps",
            "rotate_speed_radps",
            "local_horizon_m",
            "local_check_ahead_m",
        )
        check_fields(self, positive, finite_positive, "finite and > 0")
        check_fields(self, ("local_check", "predict_walkers"), lambda v: isinstance(v, bool), "a bool")
        check_fields(self, ("replan_period_steps", "stuck_window_steps"), lambda v: _whole(v) and v >= 1, "an int >= 1")
        check_fields(self, ("backoff_steps", "rotate_steps"), lambda v: _whole(v) and v >= 0, "an int >= 0")
        if self.backoff_speed_mps > self.follower.max_linear_mps:
            raise ValueError(
                f"backoff_speed_mps must be <= {self.follower.max_linear_mps}, got {self.backoff_speed_mps}"
            )
        if self.rotate_speed_radps > self.follower.max_angular_radps:
            raise ValueError(
                f"rotate_speed_radps must be <= {self.follower.max_angular_radps}, got {self.rotate_speed_radps}"
            )

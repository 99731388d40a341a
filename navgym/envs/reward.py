"""NavEnv's reward terms, the goal distance and the env's own dead reckoning (pure numpy); which pose judges an
episode is decided in ``navgym.envs.judge``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.checks import check_fields
from navgym.slam.motion import dead_reckon as _arc_dead_reckon

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RewardWeights:
    """r = progress_weight_per_m * (d_prev - d) + success_bonus [goal] - collision_penalty [contact]
    - time_penalty_per_step."""

    progress_weight_per_m: float = 10.0
    success_bonus: float = 10.0
    collision_penalty: float = 10.0
    time_penalty_per_step: float = 0.01

    def __post_init__(self) -> None:
        names = ("progress_weight_per_m", "success_bonus", "collision_penalty", "time_penalty_per_step")
        check_fields(self, names, lambda v: math.isfinite(v) and v >= 0, "finite and >= 0")


def reward_terms(
    prev_distance_m: float, distance_m: float, reached: bool, collision: bool, w: RewardWeights
) -> dict[str, float]:
    """Each term of the step reward; the reward is their sum (see NavEnv's ``## Rewards``)."""
    return {
        "progress": w.progress_weight_per_m * (prev_distance_m - distance_m),
        "success": w.success_bonus if reached else 0.0,
        "collision": -w.collision_penalty if collision else 0.0,
        "time": -w.time_penalty_per_step,
    }


def goal_distance(pose: FloatArray, goal_xy: FloatArray) -> float:
    """Euclidean distance [m] from the robot centre (base_footprint) to the goal."""
    return math.hypot(float(goal_xy[0] - pose[0]), float(goal_xy[1] - pose[1]))


def dead_reckon(pose: FloatArray, dticks: NDArray[np.int64]) -> FloatArray:
    """Pose after wheel tick increments (left, right) with the nominal wheel radius and track
    (:func:`navgym.slam.motion.dead_reckon`, eq. 3.19-3.21)."""
    return _arc_dead_reckon(pose, dticks)

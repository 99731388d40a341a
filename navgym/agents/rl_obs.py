"""Observation/action adapters between ``EKFNav`` envs and learned policies (no torch here).

``RLObservation`` turns the SLAM wrapper's observation into a small Dict of normalised Boxes that
SB3's ``MultiInputPolicy`` consumes: sector-minimum lidar ranges, the goal in the *estimated* robot
frame, the last command and the filter's pose standard deviations. Everything comes from the
estimate, so a policy trained on it runs unchanged on the real robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from navgym.agents.curriculum import WorldCurriculum  # lives with the other curriculum; importable from here
from navgym.constants import LIDAR_MAX_RANGE_M, MAX_ANGULAR_RADPS, MAX_LINEAR_MPS

__all__ = [
    "GOAL_SCALE_M",
    "RLObservation",
    "WorldCurriculum",
    "sector_min",
    "transform_observation",
    "unit_to_action",
]

GOAL_SCALE_M = 5.0


def sector_min(
    scan: NDArray[np.floating], n_sectors: int, max_range_m: float = LIDAR_MAX_RANGE_M
) -> NDArray[np.float32]:
    """Min range per angular sector, no-return beams (0.0) counted as ``max_range_m``, scaled to [0, 1]."""
    r = np.asarray(scan, dtype=np.float64)
    if r.ndim != 1 or len(r) % n_sectors:
        raise ValueError(f"scan length {r.shape} must be 1-D and divisible by n_sectors={n_sectors}")
    r = np.where(r > 0.0, np.minimum(r, max_range_m), max_range_m)
    return (r.reshape(n_sectors, -1).min(axis=1) / max_range_m).astype(np.float32)


class RLObservation(gym.ObservationWrapper):
    """EKFNav observation -> {scan: (n_sectors,), goal: (3,), last_action: (2,), pose_std: (3,)}.

    ``goal`` = (min(d, 5 m) / 5 m, cos(bearing), sin(bearing)) from ``goal_polar``; ``last_action``
    is scaled by the TurtleBot3 limits to [-1, 1]; ``pose_std`` = sqrt(diag(pose_cov)) clipped to 1.
    """

    def __init__(self, env: gym.Env, n_sectors: int = 36) -> None:
        super().__init__(env)
        if n_sectors < 1:
            raise ValueError(f"n_sectors must be >= 1, got {n_sectors}")
        self.n_sectors = int(n_sectors)
        self.observation_space = spaces.Dict(
            {
                "scan": spaces.Box(0.0, 1.0, (self.n_sectors,), np.float32),
                "goal": spaces.Box(np.array([0.0, -1.0, -1.0], np.float32), np.ones(3, np.float32)),
                "last_action": spaces.Box(-1.0, 1.0, (2,), np.float32),
                "pose_std": spaces.Box(0.0, 1.0, (3,), np.float32),
            }
        )

    def observation(self, observation: Mapping[str, Any]) -> dict[str, NDArray[np.float32]]:
        return transform_observation(observation, self.n_sectors)


def transform_observation(obs: Mapping[str, Any], n_sectors: int) -> dict[str, NDArray[np.float32]]:
    """The pure function behind :class:`RLObservation` (agents call it on raw env observations)."""
    d, b = (float(v) for v in np.asarray(obs["goal_polar"], dtype=np.float64).reshape(2))
    cov = np.asarray(obs["pose_cov"], dtype=np.float64).reshape(3, 3)
    last = np.asarray(obs["last_action"], dtype=np.float64).reshape(2) / np.array([MAX_LINEAR_MPS, MAX_ANGULAR_RADPS])
    return {
        "scan": sector_min(np.asarray(obs["scan"]), n_sectors),
        "goal": np.array([min(d, GOAL_SCALE_M) / GOAL_SCALE_M, np.cos(b), np.sin(b)], dtype=np.float32),
        "last_action": np.clip(last, -1.0, 1.0).astype(np.float32),
        "pose_std": np.clip(np.sqrt(np.clip(np.diag(cov), 0.0, None)), 0.0, 1.0).astype(np.float32),
    }


def unit_to_action(a: NDArray[np.floating], space: spaces.Box) -> NDArray[np.float32]:
    """[-1, 1] policy output -> env action within ``space`` (the inverse of RescaleAction)."""
    u = np.clip(np.asarray(a, dtype=np.float64).reshape(space.shape), -1.0, 1.0)
    return (space.low + (u + 1.0) * 0.5 * (space.high - space.low)).astype(np.float32)

"""What the EKF-SLAM wrapper's agent sees: :class:`ObservationSettings`, the observation space, the
observation and the ``info`` entries built from the SLAM estimate (split from ``slam_wrapper.py``, which
re-exports the settings).

The table of keys, bounds and units is in :class:`navgym.envs.slam_wrapper.EKFSLAMWrapper`'s docstring."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from navgym.checks import field_names, from_mapping
from navgym.constants import LIDAR_MAX_RANGE_M
from navgym.envs.nav_inputs import GOAL_BOUND_M
from navgym.envs.slam_support import local_map_patch
from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.grid import OccupancyGrid
from navgym.slam.pipeline import SlamEstimate
from navgym.slam.stats import nees

__all__ = [
    "COV_BOUND",
    "XY_BOUND_M",
    "ObservationSettings",
    "build_info",
    "build_observation",
    "observation_space",
]

XY_BOUND_M = GOAL_BOUND_M  # |x|, |y| of any indoor pose (NavEnv's goal bound); values are clipped to it
COV_BOUND = 1.0e4  # |covariance entries| in the observation, clipped (100 m / 100 rad 1-sigma)


@dataclass(frozen=True, slots=True)
class ObservationSettings:
    """What the wrapper's observation contains (see the wrapper's table); SLAM settings are SlamSettings."""

    local_map_size: int = 0
    local_map_resolution_m: float = 0.05
    scan_downsample: int = 1
    flat_cov: bool = False

    def __post_init__(self) -> None:
        for name in ("local_map_size", "scan_downsample"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | np.integer)
                or v < (1 if name == "scan_downsample" else 0)
            ):
                raise ValueError(f"{name} must be an integer >= {1 if name == 'scan_downsample' else 0}, got {v!r}")
        v = self.local_map_resolution_m
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"local_map_resolution_m must be finite and > 0, got {v!r}")
        if not isinstance(self.flat_cov, bool | np.bool_):
            raise ValueError(f"flat_cov must be a bool, got {self.flat_cov!r}")

    @classmethod
    def field_names(cls) -> frozenset[str]:
        return field_names(cls)

    @classmethod
    def from_mapping(
        cls, base: ObservationSettings | Mapping[str, Any] | None = None, **overrides: Any
    ) -> ObservationSettings:
        """``base`` (settings, a mapping of fields, or None for the defaults) with ``overrides``."""
        return from_mapping(cls, base, overrides, arg="observation", label="observation")

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def _f32(*v: float) -> NDArray[np.float32]:
    return np.array(v, dtype=np.float32)


def observation_space(settings: ObservationSettings, n_beams: int, action_space: spaces.Box) -> spaces.Dict:
    """The ``Dict`` space for scans of ``n_beams`` beams (``scan_downsample`` must divide it) and the
    wrapped env's action space (``last_action``)."""
    k = settings.scan_downsample
    if n_beams % k:
        raise ValueError(f"scan_downsample must divide the {n_beams} beams, got {k}")
    b = n_beams // k
    obs: dict[str, spaces.Space[Any]] = {
        "scan": spaces.Box(0.0, LIDAR_MAX_RANGE_M, (b,), np.float32),
        "valid": spaces.MultiBinary(b),
        "pose": spaces.Box(
            _f32(-XY_BOUND_M, -XY_BOUND_M, -np.pi), _f32(XY_BOUND_M, XY_BOUND_M, np.pi), (3,), np.float32
        ),
        "pose_cov": spaces.Box(-COV_BOUND, COV_BOUND, (9,) if settings.flat_cov else (3, 3), np.float32),
        "goal_polar": spaces.Box(
            _f32(0.0, -np.pi), _f32(2.0 * np.hypot(XY_BOUND_M, XY_BOUND_M), np.pi), (2,), np.float32
        ),
        "last_action": spaces.Box(action_space.low, action_space.high, (2,), np.float32),
    }
    if settings.local_map_size > 0:
        n = settings.local_map_size
        obs["local_map"] = spaces.Box(0, 255, (n, n), np.uint8)
    return spaces.Dict(obs)


def build_observation(
    settings: ObservationSettings,
    env_obs: Mapping[str, Any],
    pose: FloatArray,
    cov: FloatArray,
    goal_xy: FloatArray,
    last_action: NDArray[np.float32],
    grid: OccupancyGrid,
) -> dict[str, Any]:
    """The observation from the wrapped env's ``scan``/``valid``, the (pose, covariance) the map uses, the
    goal in the world frame, the last clipped command and the occupancy grid (for ``local_map``)."""
    scan = np.asarray(env_obs["scan"], dtype=np.float32)
    valid = np.asarray(env_obs["valid"], dtype=bool)
    k = settings.scan_downsample
    if k > 1:  # each group of k beams: the nearest valid return, 0 where none is valid
        s, v = scan.reshape(-1, k), valid.reshape(-1, k)
        scan = np.where(v, s, np.inf).min(axis=1)
        valid = np.asarray(v.any(axis=1))
        scan = np.where(valid, scan, 0.0).astype(np.float32)
    d = goal_xy - pose[:2]
    bearing = wrap_angle(np.arctan2(d[1], d[0]) - pose[2])
    xy = np.clip(pose[:2], -XY_BOUND_M, XY_BOUND_M)
    c = np.clip(cov, -COV_BOUND, COV_BOUND)
    out: dict[str, Any] = {
        "scan": scan,
        "valid": valid.astype(np.int8),
        "pose": np.array([xy[0], xy[1], wrap_angle(pose[2])], dtype=np.float32),
        "pose_cov": (c.reshape(9) if settings.flat_cov else c).astype(np.float32),
        "goal_polar": np.array([np.hypot(*d), bearing], dtype=np.float32),
        "last_action": last_action.copy(),
    }
    if settings.local_map_size > 0:
        out["local_map"] = local_map_patch(grid, pose, settings.local_map_size, settings.local_map_resolution_m)
    return out


def build_info(
    info: Mapping[str, Any], est: SlamEstimate, n_landmarks: int, noise_model: str, true_pose: FloatArray | None
) -> dict[str, Any]:
    """The wrapped env's ``info`` with the SLAM entries of the wrapper's ``## Information`` section; the pose
    error and NEES need the true pose (simulation only)."""
    out = dict(info)
    st = est.stats
    out.update(
        pose_est=est.pose.copy(),
        pose_est_cov=est.pose_cov.copy(),
        pose_odom=est.odom_pose.copy(),
        pose_obs=est.map_pose.copy(),
        nis=[float(v) for v in st.nis],
        n_landmarks=int(n_landmarks),
        n_confirmed=est.n_confirmed,
        n_tentative=est.n_tentative,
        merged=est.merged,
        pruned=est.pruned,
        associated=int(st.associated),
        new=int(st.new),
        rejected=int(st.rejected),
        n_detections=int(est.n_detections),
        pose_sources=list(est.sources),
        lost=bool(est.lost),
        steps_since_localised=int(est.steps_since_localised),
        noise_model=noise_model,
    )
    if true_pose is not None:
        e = true_pose - est.pose
        e[2] = wrap_angle(e[2])
        out["pose_error_m"] = float(np.hypot(e[0], e[1]))
        v = float(nees(e, est.pose_cov))
        if math.isfinite(v):  # undefined while the covariance is singular (the known start): left out
            out["nees"] = v
    return out

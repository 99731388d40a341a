"""Pieces of the SLAM wrapper that need no env: noise matching, dead reckoning, NEES, the local map.

Pure numpy over ``navgym.slam``; :mod:`navgym.envs.slam_wrapper` composes them into ``EKFNav``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.constants import WHEEL_RADIUS_M
from navgym.geometry import FloatArray
from navgym.robot.sensor_models import OdometryNoiseConfig
from navgym.slam.ekf import EKFConfig
from navgym.slam.grid import OccupancyGrid
from navgym.slam.landmarks import LandmarkConfig
from navgym.slam.motion import (
    MotionNoiseConfig,
    body_twist,
    motion_jacobian,
    motion_jacobian_wheels,
    motion_model,
    ticks_to_wheel_increments,
    wheel_process_noise,
)

__all__ = [
    "RANK_TOL",
    "UNKNOWN_U8",
    "dead_reckoning_step",
    "landmark_config_for",
    "local_map_patch",
    "motion_noise_for",
    "pose_nees",
]

UNKNOWN_U8 = 128  # local-map value of never-observed cells
RANK_TOL = 1e-9  # as navgym.eval.metrics.RANK_TOL: eigenvalues below RANK_TOL x the largest = singular


def motion_noise_for(odometry: OdometryNoiseConfig | None) -> MotionNoiseConfig:
    """The filter's wheel-space process noise matched to the simulator's odometry error model.

    Per-step slip (``slip_std``) is white noise on each increment: ``wheel_noise_frac``. The per-episode
    wheel-radius error (``wheel_scale_std``) is a bias the filter does not estimate; it is covered by
    the random-walk term, whose variance per radian turned equals the bias variance accumulated over
    one metre of travel (1/r rad), so the filter stays consistent between landmark corrections.
    """
    cfg = odometry or OdometryNoiseConfig()
    if not cfg.enabled:
        return MotionNoiseConfig(wheel_noise_frac=0.0, wheel_noise_var_per_rad=0.0)
    rad_per_m = 1.0 / WHEEL_RADIUS_M
    return MotionNoiseConfig(wheel_noise_frac=cfg.slip_std, wheel_noise_var_per_rad=cfg.wheel_scale_std**2 * rad_per_m)


def local_map_patch(grid: OccupancyGrid, pose: FloatArray, size: int, resolution_m: float) -> NDArray[np.uint8]:
    """Egocentric (size, size) uint8 patch of occupancy probability x 255 centred on ``pose``.

    Row 0 is ``size/2`` cells ahead of the robot (+x up), column 0 is on its left (+y left); cells never
    observed or outside the grid read 128. Nearest-neighbour samples of the world grid (eq. 4.7).
    """
    k = (size - 1) / 2.0 - np.arange(size)
    xr, yr = np.meshgrid(k * resolution_m, k * resolution_m, indexing="ij")  # (row, col) -> x ahead, y left
    c, s = np.cos(pose[2]), np.sin(pose[2])
    wx = pose[0] + c * xr - s * yr
    wy = pose[1] + s * xr + c * yr
    rc = grid.world_to_cell(np.stack([wx, wy], axis=-1))
    inside = grid.in_bounds(rc)
    r = np.where(inside, rc[..., 0], 0)
    cc = np.where(inside, rc[..., 1], 0)
    p = np.rint(255.0 * grid.probability()[r, cc]).astype(np.uint8)
    return np.where(inside & grid.observed[r, cc], p, UNKNOWN_U8).astype(np.uint8)


def landmark_config_for(lidar: Any) -> LandmarkConfig:
    """Detector range noise matched to the LDS-01 model of the backend."""
    base = LandmarkConfig()
    if lidar.noise == "gaussian":
        return replace(base, range_noise_std_m=lidar.gaussian_std_m, range_noise_frac=0.0)
    if lidar.noise == "none":
        return replace(base, range_noise_std_m=max(lidar.resolution_m, 1e-3), range_noise_frac=0.0)
    return replace(base, range_noise_std_m=0.010 / 3.0, range_noise_frac=0.035 / 3.0)  # LDS-01 (LidarConfig)


def dead_reckoning_step(
    pose: FloatArray, cov: FloatArray, dticks: NDArray[np.int64], config: EKFConfig
) -> tuple[FloatArray, FloatArray]:
    """One odometry-only step from encoder tick increments, with the filter's motion model and noise:
    pose' = g(pose, u) (eq. 3.20/3.21), Sigma' = A Sigma A^T + W Q W^T (eq. 3.22, Q in wheel space)."""
    dphi = ticks_to_wheel_increments(dticks)  # eq. 3.19 input
    u = body_twist(dphi, config.wheel_radius_m, config.half_track_m)
    a = motion_jacobian(pose, u)
    w = motion_jacobian_wheels(pose, dphi, config.wheel_radius_m, config.half_track_m)
    q = wheel_process_noise(dphi, config.motion_noise)
    return motion_model(pose, u), a @ cov @ a.T + w @ q @ w.T


def pose_nees(err: FloatArray, cov: FloatArray) -> float | None:
    """e^T Sigma^-1 e for a (3,) pose error (heading already wrapped); None if Sigma is numerically
    singular (smallest eigenvalue <= RANK_TOL x largest), as right after the known start."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    if not (vals[-1] > 0 and vals[0] > RANK_TOL * vals[-1]):
        return None
    return float(np.sum((vecs.T @ err) ** 2 / vals))

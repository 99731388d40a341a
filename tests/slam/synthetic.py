"""A synthetic differential-drive robot among point landmarks, with exactly the noise EKFSLAM assumes.

Generative model (the filter's own): the robot reports wheel increments dphi_meas; the true
increments are dphi_meas + N(0, Q(dphi_meas)) with Q from ``wheel_process_noise``; the true pose
follows the exact motion model. Each landmark within ``max_range_m`` and the field of view gives
z = h(true pose, landmark) + N(0, R). The default world is the TurtleBot3 world's 3x3 grid of
cylinders at {-1.1, 0, 1.1}^2 (radius 0.15; the filter tracks the centres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navgym.constants import HALF_TRACK_M, WHEEL_RADIUS_M
from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.ekf import EKFSLAM, EKFConfig
from navgym.slam.motion import MotionNoiseConfig, body_twist, motion_model, wheel_process_noise
from navgym.slam.types import Detection

GRID_3X3 = np.array([(x, y) for x in (-1.1, 0.0, 1.1) for y in (-1.1, 0.0, 1.1)])
DEFAULT_R = np.diag([0.02**2, 0.02**2])


def wheel_increments(v_mps: float, omega_radps: float, dt_s: float) -> FloatArray:
    """Inverse kinematics eq. 3.17-3.18 integrated over dt: (dphi_l, dphi_r) [rad]."""
    return np.array([(v_mps - HALF_TRACK_M * omega_radps), (v_mps + HALF_TRACK_M * omega_radps)]) * (
        dt_s / WHEEL_RADIUS_M
    )


@dataclass
class SyntheticRobot:
    pose: FloatArray
    rng: np.random.Generator
    noise: MotionNoiseConfig = field(default_factory=MotionNoiseConfig)
    landmarks: FloatArray = field(default_factory=lambda: GRID_3X3.copy())
    R: FloatArray = field(default_factory=lambda: DEFAULT_R.copy())
    max_range_m: float = 1.5
    fov_rad: float = 2.0 * math.pi

    def __post_init__(self) -> None:
        self.pose = np.asarray(self.pose, dtype=np.float64).copy()
        self._chol_r = np.linalg.cholesky(self.R)

    def move(self, dphi_meas: FloatArray) -> None:
        """Apply the true wheel motion behind the reported increments dphi_meas."""
        q = wheel_process_noise(dphi_meas, self.noise)
        true = dphi_meas + self.rng.normal(size=2) * np.sqrt(np.diag(q))
        self.pose = motion_model(self.pose, body_twist(true))

    def observe(self) -> tuple[list[Detection], list[int]]:
        """Noisy range-bearing detections of the visible landmarks and their ids (index in ``landmarks``)."""
        delta = self.landmarks - self.pose[:2]
        r = np.hypot(delta[:, 0], delta[:, 1])  # eq. 3.23
        b = wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - self.pose[2])
        ids = np.flatnonzero((r <= self.max_range_m) & (np.abs(b) <= 0.5 * self.fov_rad))
        z = np.column_stack([r[ids], b[ids]]) + self.rng.normal(size=(ids.size, 2)) @ self._chol_r.T
        z[:, 1] = wrap_angle(z[:, 1])
        return [Detection(z=zi, R=self.R) for zi in z], ids.tolist()


def loop_command(t_s: float) -> tuple[float, float]:
    """A loop of radius ~0.55 m around the centre cylinder, with a slowly varying turn rate."""
    v = 0.12
    return v, v / 0.55 + 0.08 * math.sin(2.0 * math.pi * t_s / 17.0)


LOOP_START = np.array([0.55, 0.0, math.pi / 2.0])


@dataclass
class Episode:
    true: FloatArray  # (T+1, 3)
    est: FloatArray  # (T+1, 3)
    est_cov: FloatArray  # (T+1, 3, 3)
    odom: FloatArray  # (T+1, 3)
    nis: list[list[float]]  # per step, NIS of each associated correction
    slam: EKFSLAM
    robot: SyntheticRobot


def run_episode(
    seed: int,
    *,
    steps: int = 300,
    dt_s: float = 0.2,
    true_noise: MotionNoiseConfig | None = None,
    filter_config: EKFConfig | None = None,
    start_cov: FloatArray | None = None,
    known: bool = False,
    R: FloatArray | None = None,
) -> Episode:
    """Drive the loop for ``steps`` control periods; the filter runs predict + update each step.

    The true start is drawn from N(LOOP_START, start_cov) (the filter's prior) when start_cov is given.
    """
    rng = np.random.default_rng(seed)
    true_noise = true_noise or MotionNoiseConfig()
    cfg = filter_config or EKFConfig(motion_noise=true_noise)
    start = LOOP_START.copy()
    if start_cov is not None:
        start = start + np.linalg.cholesky(start_cov) @ rng.normal(size=3)
    robot = SyntheticRobot(start, rng, true_noise, R=DEFAULT_R if R is None else R)
    slam = EKFSLAM(LOOP_START, cfg, start_cov)
    odom = LOOP_START.copy()
    true, est, est_cov, odo, nis = [robot.pose.copy()], [slam.pose], [slam.pose_cov], [odom.copy()], []
    for k in range(steps):
        dphi = wheel_increments(*loop_command(k * dt_s), dt_s)
        robot.move(dphi)
        slam.predict_wheels(dphi)
        odom = motion_model(odom, body_twist(dphi))
        dets, ids = robot.observe()
        stats = slam.update_known(dets, ids) if known else slam.update(dets)
        true.append(robot.pose.copy())
        est.append(slam.pose)
        est_cov.append(slam.pose_cov)
        odo.append(odom.copy())
        nis.append(list(stats.nis))
    return Episode(np.array(true), np.array(est), np.array(est_cov), np.array(odo), nis, slam, robot)

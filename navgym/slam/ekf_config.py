"""EKF-SLAM settings and the outcome of one update (:mod:`navgym.slam.ekf`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from scipy.stats import chi2

from navgym.constants import HALF_TRACK_M, WHEEL_RADIUS_M
from navgym.slam.motion import MotionNoiseConfig

__all__ = ["EKFConfig", "UpdateStats"]


@dataclass(frozen=True, slots=True)
class EKFConfig:
    """EKF-SLAM settings.

    ``gate_prob``: chi-square (2 dof) probability of the association gate (0.99 -> D^2 < 9.21).
    ``new_landmark_prob``: larger probability whose quantile a detection must exceed for every
    landmark to start a new one (0.9999 -> D^2 > 18.42). ``max_wheel_increment_rad`` and
    ``max_range_m`` bound what ``predict``/``update`` accept (larger values are glitches and raise).
    Biases constant over a run, carried as consider parameters (not estimated; Schmidt-Kalman, see
    :mod:`navgym.slam.ekf_update`), beta = (range scale, range offset, left wheel radius, right wheel
    radius, track), each a fraction of nominal except the offset [m]: ``range_bias_std`` 1-sigma of the
    lidar's (scale, offset), ``range_bias_lever_m`` the range at which the scale acts on nothing (the
    landmark radius), ``wheel_bias_std`` 1-sigma of each wheel's effective radius and of the track.
    All zero (the default): the plain EKF.
    """

    gate_prob: float = 0.99
    new_landmark_prob: float = 0.9999
    wheel_radius_m: float = WHEEL_RADIUS_M
    half_track_m: float = HALF_TRACK_M
    motion_noise: MotionNoiseConfig = field(default_factory=MotionNoiseConfig)
    max_landmarks: int = 1000
    initial_capacity: int = 16
    max_wheel_increment_rad: float = 1.0e4
    min_range_m: float = 1.0e-3
    max_range_m: float = 1.0e4
    range_bias_std: tuple[float, float] = (0.0, 0.0)
    range_bias_lever_m: float = 0.0
    wheel_bias_std: tuple[float, float] = (0.0, 0.0)  # (each wheel's radius, track), fractions
    gyro_noise_density: float = 0.0  # [rad/s/sqrt(Hz)]
    gyro_bias_std: float = 0.0  # [rad/s]

    def __post_init__(self) -> None:
        if not 0.0 < self.gate_prob < 1.0:
            raise ValueError(f"gate_prob must be in (0, 1), got {self.gate_prob}")
        if not self.gate_prob <= self.new_landmark_prob < 1.0:
            raise ValueError(
                f"new_landmark_prob must be in [gate_prob, 1) = [{self.gate_prob}, 1), got {self.new_landmark_prob}"
            )
        for name in ("wheel_radius_m", "half_track_m", "max_wheel_increment_rad", "min_range_m", "max_range_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if self.min_range_m >= self.max_range_m:
            raise ValueError(f"min_range_m must be < max_range_m, got {self.min_range_m}, {self.max_range_m}")
        if not isinstance(self.motion_noise, MotionNoiseConfig):
            raise ValueError(f"motion_noise must be a MotionNoiseConfig, got {self.motion_noise!r}")
        rb = tuple(self.range_bias_std)
        if len(rb) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) and v >= 0.0 for v in rb):
            raise ValueError(f"range_bias_std must be two finite stds >= 0 (scale, offset [m]), got {rb!r}")
        object.__setattr__(self, "range_bias_std", (float(rb[0]), float(rb[1])))
        wb = tuple(self.wheel_bias_std)
        if len(wb) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v < 0.5 for v in wb):
            raise ValueError(f"wheel_bias_std must be two stds in [0, 0.5) (wheel radius, track), got {wb!r}")
        object.__setattr__(self, "wheel_bias_std", (float(wb[0]), float(wb[1])))
        for name in ("gyro_noise_density", "gyro_bias_std"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v < 1.0):
                raise ValueError(f"{name} must be finite and in [0, 1) (rad/s units), got {v!r}")
        if not (math.isfinite(self.range_bias_lever_m) and self.range_bias_lever_m >= 0.0):
            raise ValueError(f"range_bias_lever_m must be finite and >= 0, got {self.range_bias_lever_m}")
        if self.max_landmarks < 0 or self.initial_capacity < 1:
            raise ValueError(
                f"need max_landmarks >= 0 and initial_capacity >= 1, got {self.max_landmarks}, {self.initial_capacity}"
            )

    @property
    def gate_d2(self) -> float:
        return float(chi2.ppf(self.gate_prob, 2))

    @property
    def new_landmark_d2(self) -> float:
        return float(chi2.ppf(self.new_landmark_prob, 2))


@dataclass(frozen=True, slots=True)
class UpdateStats:
    """Outcome of one ``update`` call. ``nis``: NIS (nu^T Psi^-1 nu) of each associated correction, in
    order; ``assignments``: per detection the landmark index it updated or created, -1 if dropped."""

    associated: int = 0
    new: int = 0
    rejected: int = 0
    nis: tuple[float, ...] = ()
    assignments: tuple[int, ...] = ()

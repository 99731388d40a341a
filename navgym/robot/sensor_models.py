"""Sensor error models shared by every simulated backend (pure numpy).

Both the PyBullet and the kinematic backend compute *true* wheel rotations and *true* ray
distances; these models turn them into what the TurtleBot3's encoders and LDS-01 report, so the two
backends produce statistically identical sensor data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from navgym.checks import check_fields
from navgym.constants import (
    LIDAR_BEAMS,
    LIDAR_MAX_RANGE_M,
    LIDAR_MIN_RANGE_M,
    LIDAR_NOISE_STD_M,
    LIDAR_RESOLUTION_M,
    TICK_TO_RAD,
)


@dataclass(frozen=True, slots=True)
class OdometryNoiseConfig:
    """Odometry error sources, so dead reckoning drifts as a real robot's does.

    ``wheel_scale_std``: per-episode relative error of each wheel's effective radius (calibration,
    tyre wear), drawn once per reset. ``slip_std``: per-step relative slip of each wheel's increment.
    """

    wheel_scale_std: float = 0.003
    slip_std: float = 0.02
    enabled: bool = True

    def __post_init__(self) -> None:
        check_fields(self, ("wheel_scale_std", "slip_std"), lambda v: np.isfinite(v) and 0.0 <= v < 0.5, "in [0, 0.5)")


class EncoderModel:
    """Cumulative integer encoder ticks (4096/rev) from true wheel angles, with the error model.

    The robot's odometry assumes the nominal wheel radius; a wheel whose effective radius differs by
    ``scale`` moves the ground ``(1 + scale)`` times as far per tick. We model this on the encoder
    side: reported angle increment = true increment / (1 + scale) * (1 + slip noise).
    """

    def __init__(self, config: OdometryNoiseConfig | None = None) -> None:
        self.config = config or OdometryNoiseConfig()
        self._scale = np.zeros(2)
        self._reported = np.zeros(2)
        self._last_true = np.zeros(2)

    def reset(self, true_angles_rad: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.int64]:
        c = self.config
        self._scale = rng.normal(0.0, c.wheel_scale_std, size=2) if c.enabled else np.zeros(2)
        self._last_true = np.asarray(true_angles_rad, dtype=np.float64).copy()
        self._reported = np.zeros(2)
        return self.ticks()

    def update(self, true_angles_rad: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.int64]:
        true = np.asarray(true_angles_rad, dtype=np.float64)
        d = true - self._last_true
        self._last_true = true.copy()
        if self.config.enabled:
            slip = rng.normal(0.0, self.config.slip_std, size=2)
            d = d / (1.0 + self._scale) * (1.0 + slip)
        self._reported += d
        return self.ticks()

    def ticks(self) -> NDArray[np.int64]:
        return np.floor(self._reported / TICK_TO_RAD + 1e-9).astype(np.int64)


# LDS-01 datasheet precision (ROBOTIS LDS-01 specification): +-10 mm for 0.12-0.499 m, +-3.5 % for 0.5-3.5 m,
# read as 3-sigma bounds. The one copy of this model: the simulators draw from it, the landmark detector's R uses it.
LDS01_PRECISION_SWITCH_M = 0.5
LDS01_PRECISION_NEAR_M = 0.010
LDS01_PRECISION_FAR_FRAC = 0.035


def lds01_range_std_m(r: NDArray[np.float64] | float, band_sigmas: float = 3.0) -> NDArray[np.float64]:
    """1-sigma LDS-01 range precision [m] at range r [m]: the datasheet band (10 mm below 0.5 m, 3.5 % x r
    from 0.5 m) read as ``band_sigmas`` sigma (3: the "ideal" simulator's reading)."""
    rr = np.asarray(r, dtype=np.float64)
    band = np.where(rr < LDS01_PRECISION_SWITCH_M, LDS01_PRECISION_NEAR_M, LDS01_PRECISION_FAR_FRAC * rr)
    return band / band_sigmas


@dataclass(frozen=True, slots=True)
class LidarConfig:
    """LDS-01 model. ``noise``: "lds01" uses the datasheet precision (+-10 mm below 0.5 m, +-3.5 %
    above, read as 3-sigma bounds), "gaussian" uses ``gaussian_std_m`` (Gazebo's 0.01 m), "none" is
    exact. Ranges are quantised to ``resolution_m`` (integer millimetres on the wire); a beam with no
    return inside [min_range_m, max_range_m] reads 0.0 as the real driver reports it."""

    beams: int = LIDAR_BEAMS
    min_range_m: float = LIDAR_MIN_RANGE_M
    max_range_m: float = LIDAR_MAX_RANGE_M
    noise: Literal["lds01", "gaussian", "none"] = "lds01"
    gaussian_std_m: float = LIDAR_NOISE_STD_M
    resolution_m: float = LIDAR_RESOLUTION_M
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.beams < 1:
            raise ValueError(f"beams must be >= 1, got {self.beams}")
        if not 0 < self.min_range_m < self.max_range_m:
            raise ValueError(f"need 0 < min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}")
        if self.noise not in ("lds01", "gaussian", "none"):
            raise ValueError(f"noise must be 'lds01', 'gaussian' or 'none', got {self.noise!r}")
        if self.gaussian_std_m < 0 or self.resolution_m < 0 or not 0 <= self.dropout_prob < 1:
            raise ValueError(
                f"need gaussian_std_m >= 0, resolution_m >= 0, 0 <= dropout_prob < 1, got "
                f"{self.gaussian_std_m}, {self.resolution_m}, {self.dropout_prob}"
            )

    @property
    def angles_rad(self) -> NDArray[np.float64]:
        """Beam i at i * 360/beams degrees counter-clockwise from the robot's +x."""
        return np.arange(self.beams, dtype=np.float64) * (2.0 * np.pi / self.beams)

    def noise_std(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """1-sigma range noise [m] at true range r."""
        if self.noise == "none":
            return np.zeros_like(r)
        if self.noise == "gaussian":
            return np.full_like(r, self.gaussian_std_m)
        return lds01_range_std_m(r)


def lidar_measure(
    true_ranges_m: NDArray[np.float64], rng: np.random.Generator, config: LidarConfig
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """True distances (inf = nothing hit) -> (scan [m] float32 with 0.0 = no return, valid mask)."""
    r = np.asarray(true_ranges_m, dtype=np.float64)
    finite = np.isfinite(r)
    rr = np.where(finite, r, 0.0)
    noisy = rr + rng.normal(0.0, 1.0, size=r.shape) * config.noise_std(rr)
    if config.resolution_m > 0:
        noisy = np.round(noisy / config.resolution_m) * config.resolution_m
    valid = finite & (noisy >= config.min_range_m) & (noisy <= config.max_range_m)
    if config.dropout_prob > 0:
        valid &= rng.random(r.shape) >= config.dropout_prob
    scan = np.where(valid, noisy, 0.0).astype(np.float32)
    return scan, valid

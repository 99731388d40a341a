"""Sensing profiles: the sensor and odometry errors of a simulated TurtleBot3, in one place (pure numpy).

Both simulated backends (PyBullet and the kinematic fake) compute *true* quantities (wheel angles, beam
ranges from the pose each beam was taken at, yaw change) and hand them to the models here, so the two
produce the same error statistics. Three profiles:

* ``"ideal"``: the backends' behaviour before profiles existed, bit for bit: every beam cast at the end
  of the period, :func:`~navgym.robot.sensor_models.lidar_measure` with the backend's ``LidarConfig`` and
  :class:`~navgym.robot.sensor_models.EncoderModel` with its ``OdometryNoiseConfig``; no per-episode
  biases; the IMU reports the true mean yaw rate. For tests and ablations.
* ``"datasheet"`` (the default): errors at the LDS-01 datasheet and plausible wheel tolerances.
* ``"harsh"``: the datasheet's accuracy band at its edges and doubled wheel tolerances.

Sources of the magnitudes (``/work/shared/turtlebot3_facts.md``): LDS-01 accuracy +-15 mm (120-499 mm)
and +-5.0 % (500-3500 mm), precision +-10 mm (120-499 mm) and +-3.5 % (500-3500 mm), 300 +- 10 rpm,
360 samples per turn at 1.8 kHz (section 4.1); gyro 0.0010642 rad/s per LSB after a 5 s start-up
calibration (section 3.3, 3.4); Gazebo's gyro noise 2e-4 rad/s per 200 Hz sample (section 7). Wheel,
track, slip, dropout, mixed-pixel and pillar tolerances have no primary source: they are the values of
issue 11, stated as assumptions next to each field.

What each profile draws per episode is a :class:`SensingTruth`; the backends expose it as
``backend.sensing_truth`` and in every frame's ``extras["ground_truth_sensing"]``. It is ground truth
for evaluation: an estimator must never read it.

Scan timing follows the real driver's convention (``navgym.real.backend.deskew_scan``): the device
measures sample n = B - 1 - i (beam i) at ``stamp - T + (n + 0.5) T / B`` with the scan stamped at the
end of the revolution (T = 0.2 s), so one deskew serves the robot and both simulators. The models
themselves are in :mod:`navgym.robot.sensing_models`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.checks import check_fields
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig, lds01_range_std_m

__all__ = [
    "SENSING_NAMES",
    "LidarErrors",
    "OdometryErrors",
    "SensingProfile",
    "SensingTruth",
    "check_compatible",
    "draw_truth",
    "resolve_sensing",
]

FloatArray = NDArray[np.float64]

SENSING_NAMES = ("ideal", "datasheet", "harsh")


@dataclass(frozen=True, slots=True)
class LidarErrors:
    """LDS-01 errors beyond the 'ideal' model. Per episode: range scale ``1 + U(-b, b)`` with
    b = ``range_scale_bound`` and offset ``U(-o, o)``, o = ``range_offset_bound_m`` (accuracy).
    Per beam: Gaussian precision noise whose std is the datasheet precision band divided by
    ``precision_band_sigmas``; a dropout with probability ``dropout_prob`` plus ``dropout_far_prob``
    times the fraction of the way from ``dropout_far_start_m`` to max range (assumption: the real
    sensor loses weak returns at long range); mixed pixels (see :func:`mixed_pixels`) where adjacent
    true ranges differ by more than ``mixed_jump_m``, of which ``mixed_none_prob`` read no return;
    ``rotation_skew``: each beam is taken at its own time over the revolution (else all at its end)."""

    range_scale_bound: float
    range_offset_bound_m: float
    precision_band_sigmas: float
    dropout_prob: float
    dropout_far_prob: float
    dropout_far_start_m: float = 2.5
    mixed_jump_m: float = 0.05
    mixed_none_prob: float = 0.3
    rotation_skew: bool = True

    def __post_init__(self) -> None:
        fractions = ("range_scale_bound", "dropout_prob", "dropout_far_prob", "mixed_none_prob")
        check_fields(self, fractions, lambda v: math.isfinite(v) and 0.0 <= v < 1.0, "in [0, 1)")
        lengths = ("range_offset_bound_m", "dropout_far_start_m", "mixed_jump_m")
        check_fields(self, lengths, lambda v: math.isfinite(v) and v >= 0.0, "finite and >= 0")
        if not (math.isfinite(self.precision_band_sigmas) and self.precision_band_sigmas > 0):
            raise ValueError(f"precision_band_sigmas must be > 0, got {self.precision_band_sigmas}")
        if self.dropout_prob + self.dropout_far_prob >= 1.0:
            raise ValueError(
                f"dropout_prob + dropout_far_prob must be < 1, got {self.dropout_prob} + {self.dropout_far_prob}"
            )

    def precision_std_m(self, r: FloatArray) -> FloatArray:
        """1-sigma precision noise [m] at true range r: the datasheet band (+-10 mm below 0.5 m, +-3.5 %
        from 0.5 m; ``navgym.robot.sensor_models``) read as ``precision_band_sigmas`` sigma."""
        return lds01_range_std_m(r, self.precision_band_sigmas)  # the one LDS-01 model

    def dropout_probability(self, r: FloatArray, max_range_m: float) -> FloatArray:
        """Probability that a beam whose true range is r reads no return (before the range gate)."""
        span = max(max_range_m - self.dropout_far_start_m, 1e-9)
        far = np.clip((np.asarray(r, dtype=np.float64) - self.dropout_far_start_m) / span, 0.0, 1.0)
        return self.dropout_prob + self.dropout_far_prob * far


@dataclass(frozen=True, slots=True)
class OdometryErrors:
    """Wheel odometry and gyro errors. Per episode: each wheel's effective radius ``1 + U(-w, w)`` times
    nominal (w = ``wheel_radius_bound``), the effective track ``1 + U(-k, k)`` times nominal
    (k = ``track_bound``), a gyro bias ``U(-g, g)`` (g = ``imu_bias_bound_radps``). Per step: each
    wheel's increment is scaled by ``1 + N(0, s)``, s = ``slip_std`` + ``slip_std_per_accel`` * |wheel
    acceleration| / MAX_WHEEL_ACCEL_RADPS2 + ``slip_std_per_turn`` * |yaw rate| /
    FIRMWARE_MAX_ANGULAR_RADPS (both ratios clipped to 1), stated for a 0.2 s step; the gyro adds white
    noise of ``imu_noise_std_radps`` per 200 Hz sample, averaged over the step."""

    wheel_radius_bound: float
    track_bound: float
    slip_std: float
    slip_std_per_accel: float
    slip_std_per_turn: float
    imu_bias_bound_radps: float
    imu_noise_std_radps: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and 0.0 <= v < 0.5):
                raise ValueError(f"{f.name} must be in [0, 0.5), got {v}")


@dataclass(frozen=True, slots=True)
class SensingProfile:
    """A named set of error models. ``lidar`` / ``odometry`` None: the 'ideal' model (the backend's
    ``LidarConfig`` / ``OdometryNoiseConfig``, scan cast at one instant). ``pillar_radius_bound_m``:
    each cylinder's radius is drawn per episode in nominal +- this (manufacturing tolerance)."""

    name: str
    lidar: LidarErrors | None = None
    odometry: OdometryErrors | None = None
    pillar_radius_bound_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.pillar_radius_bound_m) and 0.0 <= self.pillar_radius_bound_m < 0.05):
            raise ValueError(f"pillar_radius_bound_m must be in [0, 0.05), got {self.pillar_radius_bound_m}")

    @property
    def is_ideal(self) -> bool:
        return self.lidar is None and self.odometry is None and self.pillar_radius_bound_m == 0.0

    @classmethod
    def ideal(cls) -> SensingProfile:
        return cls("ideal")

    @classmethod
    def datasheet(cls) -> SensingProfile:
        """Errors at the LDS-01 datasheet and plausible TurtleBot3 tolerances (the default)."""
        return cls(
            "datasheet",
            LidarErrors(
                range_scale_bound=0.01,  # datasheet accuracy +-5.0 % (0.5-3.5 m); issue 11: +-1 % per unit
                range_offset_bound_m=0.010,  # datasheet accuracy +-15 mm (0.12-0.5 m); issue 11: +-10 mm
                precision_band_sigmas=2.0,  # datasheet precision +-10 mm / +-3.5 %, read as 2 sigma
                dropout_prob=0.02,  # assumption (issue 11): ~2 % of beams lost at any range
                dropout_far_prob=0.10,  # assumption: +10 % at 3.5 m, rising linearly from 2.5 m
                mixed_none_prob=0.3,  # assumption: a straddling beam reads no return 3 times in 10
            ),
            OdometryErrors(
                wheel_radius_bound=0.01,  # assumption (issue 11): +-1 % per wheel (tyre wear, load)
                track_bound=0.01,  # assumption (issue 11): +-1 % (contact across the 18 mm tyre width)
                slip_std=0.015,  # assumption (issue 11, ~2 %): 1.5 % + up to 1 % with accel, 1 % turning
                slip_std_per_accel=0.01,
                slip_std_per_turn=0.01,
                imu_bias_bound_radps=0.0010642,  # assumption: one gyro LSB (facts 3.3) left after calibration
                imu_noise_std_radps=2e-4,  # Gazebo's tb3_imu gyro noise per 200 Hz sample (facts 7)
            ),
            pillar_radius_bound_m=0.005,  # assumption (issue 11): +-5 mm manufacturing tolerance
        )

    @classmethod
    def harsh(cls) -> SensingProfile:
        """The datasheet's accuracy band at its edges, precision as 1 sigma, doubled wheel tolerances."""
        return cls(
            "harsh",
            LidarErrors(
                range_scale_bound=0.03,  # issue 11: scale up to +-3 % (inside the +-5 % accuracy band)
                range_offset_bound_m=0.015,  # the +-15 mm accuracy band's edge
                precision_band_sigmas=1.0,  # the precision band as 1 sigma
                dropout_prob=0.04,  # assumption: twice the datasheet profile's
                dropout_far_prob=0.20,  # assumption: twice the datasheet profile's
                mixed_none_prob=0.5,  # assumption
            ),
            OdometryErrors(
                wheel_radius_bound=0.02,  # issue 11: +-2 % per wheel
                track_bound=0.02,  # issue 11: +-2 %
                slip_std=0.03,  # issue 11: 3 % .. 5 % (3 % + up to 1 % with accel, 1 % turning)
                slip_std_per_accel=0.01,
                slip_std_per_turn=0.01,
                imu_bias_bound_radps=3 * 0.0010642,  # assumption: three gyro LSB
                imu_noise_std_radps=1e-3,  # assumption: 5x Gazebo's
            ),
            pillar_radius_bound_m=0.010,  # issue 11: +-10 mm
        )


def resolve_sensing(sensing: str | SensingProfile) -> SensingProfile:
    """A profile name (``"ideal"``, ``"datasheet"``, ``"harsh"``) or a SensingProfile -> SensingProfile."""
    if isinstance(sensing, SensingProfile):
        return sensing
    if sensing == "ideal":
        return SensingProfile.ideal()
    if sensing == "datasheet":
        return SensingProfile.datasheet()
    if sensing == "harsh":
        return SensingProfile.harsh()
    raise ValueError(f"sensing must be one of {SENSING_NAMES} or a SensingProfile, got {sensing!r}")


def check_compatible(profile: SensingProfile, lidar: LidarConfig, odometry: OdometryNoiseConfig) -> None:
    """A non-ideal profile models the lidar noise and the odometry errors itself, so a ``LidarConfig``
    with non-default noise fields or a non-default ``OdometryNoiseConfig`` would be silently ignored:
    ValueError instead (use ``sensing="ideal"`` to keep those models)."""
    if profile.lidar is not None:
        default = LidarConfig()
        for name in ("noise", "gaussian_std_m", "dropout_prob"):
            if getattr(lidar, name) != getattr(default, name):
                raise ValueError(
                    f"lidar.{name}={getattr(lidar, name)!r} applies to sensing='ideal' only; the "
                    f"{profile.name!r} profile models the lidar noise itself (pass sensing='ideal' to use it)"
                )
    if profile.odometry is not None and odometry != OdometryNoiseConfig():
        raise ValueError(
            f"odometry={odometry!r} applies to sensing='ideal' only; the {profile.name!r} profile models the "
            "odometry errors itself (pass sensing='ideal' to use it)"
        )


# ----------------------------------------------------------------------------- per-episode truth
@dataclass(frozen=True)
class SensingTruth:
    """What a profile drew for one episode. GROUND TRUTH, for evaluation only: an estimator must be
    configured from nominal values and never read this. ``range_scale`` / ``range_offset_m``: reported
    range = scale * true + offset (before noise); ``wheel_radius_scale`` (left, right) and
    ``track_scale``: effective / nominal; ``imu_bias_radps``: gyro yaw bias; ``pillar_radii_m``: the
    radius of each world cylinder this episode (same order as ``World.cylinders``)."""

    profile: str
    range_scale: float = 1.0
    range_offset_m: float = 0.0
    wheel_radius_scale: tuple[float, float] = (1.0, 1.0)
    track_scale: float = 1.0
    imu_bias_radps: float = 0.0
    pillar_radii_m: FloatArray = field(default_factory=lambda: np.zeros(0))

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["pillar_radii_m"] = np.asarray(self.pillar_radii_m).tolist()
        return d


def draw_truth(profile: SensingProfile, rng: np.random.Generator, nominal_radii_m: FloatArray) -> SensingTruth:
    """One episode's draws, in a fixed order (so both backends consume the stream alike). The ideal
    profile draws nothing (the random stream stays as it was before profiles existed)."""
    radii = np.asarray(nominal_radii_m, dtype=np.float64).reshape(-1).copy()
    if profile.is_ideal:
        return SensingTruth(profile.name, pillar_radii_m=radii)
    scale, offset, wheels, track, bias = 1.0, 0.0, (1.0, 1.0), 1.0, 0.0
    if profile.lidar is not None:
        le = profile.lidar
        scale = 1.0 + float(rng.uniform(-le.range_scale_bound, le.range_scale_bound))
        offset = float(rng.uniform(-le.range_offset_bound_m, le.range_offset_bound_m))
    if profile.odometry is not None:
        oe = profile.odometry
        w = 1.0 + rng.uniform(-oe.wheel_radius_bound, oe.wheel_radius_bound, size=2)
        wheels = (float(w[0]), float(w[1]))
        track = 1.0 + float(rng.uniform(-oe.track_bound, oe.track_bound))
        bias = float(rng.uniform(-oe.imu_bias_bound_radps, oe.imu_bias_bound_radps))
    b = profile.pillar_radius_bound_m
    if b > 0 and len(radii):
        radii = radii + rng.uniform(-b, b, size=len(radii))
    return SensingTruth(profile.name, scale, offset, wheels, track, bias, radii)

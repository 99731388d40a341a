"""Every setting of the SLAM pipeline in one frozen object, and how the filter's noise is chosen.

The estimator is configured from nominal, published values only (``noise_model="nominal"``, the
default): nominal kinematics (``constants``), the LDS-01 datasheet precision for R, a nominal pillar
radius with a stated tolerance, and stated wheel tolerances for Q. It never reads the simulator's error
settings. ``noise_model="oracle"`` is the ablation that matches Q and R to the simulator's own odometry
and lidar error models (what the filter would do if it were told the truth); reports say which was used.

``SlamSettings`` round-trips through plain JSON (``to_dict`` / ``from_mapping``), so it can travel in the
kwargs of a Gymnasium ``EnvSpec``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from navgym.checks import field_names, from_mapping
from navgym.constants import LIDAR_SCAN_PERIOD_S, MAX_WHEEL_ACCEL_RADPS2, WHEEL_RADIUS_M
from navgym.robot.sensing import SensingProfile, resolve_sensing
from navgym.robot.sensing_models import IMU_RATE_HZ
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.slam.ekf import EKFConfig
from navgym.slam.landmarks import LandmarkConfig
from navgym.slam.motion import MotionNoiseConfig

__all__ = [
    "NOISE_MODELS",
    "POSE_SOURCES",
    "SCAN_MATCH_MODES",
    "SlamSettings",
    "nominal_ekf_config",
    "nominal_landmark_config",
    "nominal_motion_noise",
    "oracle_landmark_config",
    "oracle_motion_noise",
]

POSE_SOURCES = ("ekf", "odom", "gt")
NOISE_MODELS = ("nominal", "oracle")
SCAN_MATCH_MODES = ("auto", "on", "off")

# Nominal tolerances of the estimator's odometry model, stated here (the TurtleBot3 publishes none):
# each wheel's effective radius within +-1 % of nominal (tyre, wear, load), read as a uniform bound
# (1-sigma = 1 % / sqrt(3)); the effective track within +-1 % (where the tyres touch); per-step slip 2 %
# 1-sigma. (Issue 11's datasheet-level profile.)
NOMINAL_WHEEL_RADIUS_TOL = 0.01
NOMINAL_TRACK_TOL = 0.01
NOMINAL_SLIP_STD = 0.02
NOMINAL_RANGE_SCALE_TOL = 0.01  # LDS-01 range scale within +-1 % (issue 11's datasheet-level bound)
NOMINAL_RANGE_OFFSET_TOL_M = 0.010  # and offset within +-10 mm (datasheet accuracy +-15 mm below 0.5 m)
FIT_RANGE_FLOOR_M = 0.002  # R's floor for what the circle fit does not model, before any range bias
# The gyro (OpenCR IMU, yaw axis): white rate noise of an MPU-9250-class MEMS gyro, 0.01 deg/s/sqrt(Hz) (the
# MPU-9250 product specification's rate noise spectral density; assumption: the OpenCR's IMU is of that
# class), with the quantisation of its 0.0010642 rad/s LSB (facts 3.4) at 200 readings/s added; the bias
# left by the firmware's start-up calibration (facts 3.3) taken as within one LSB, a uniform bound.
GYRO_LSB_RADPS = 0.0010642
NOMINAL_GYRO_NOISE_DENSITY = math.hypot(math.radians(0.01), GYRO_LSB_RADPS / math.sqrt(12.0 * 200.0))
NOMINAL_GYRO_BIAS_TOL_RADPS = GYRO_LSB_RADPS
GYRO_MODES = ("auto", "off")


def _wheel_space_noise(scale_std: float, slip_std: float) -> MotionNoiseConfig:
    """Q in wheel space: slip is white noise on each increment (``wheel_noise_frac``); a per-episode
    wheel-radius error of 1-sigma ``scale_std`` is a bias the filter does not estimate, covered by the
    random-walk term whose variance per radian turned equals the bias variance accumulated over one
    metre of travel (1/r rad), so the filter stays consistent between landmark corrections."""
    return MotionNoiseConfig(wheel_noise_frac=slip_std, wheel_noise_var_per_rad=scale_std**2 / WHEEL_RADIUS_M)


def nominal_motion_noise() -> MotionNoiseConfig:
    """The filter's Q from the stated nominal tolerances (no simulator setting is read)."""
    return _wheel_space_noise(NOMINAL_WHEEL_RADIUS_TOL / math.sqrt(3.0), NOMINAL_SLIP_STD)


def nominal_ekf_config() -> EKFConfig:
    """The filter from nominal values: Q from the wheel tolerances (``nominal_motion_noise``); the LDS-01's
    range scale (+-1 %) and offset (+-10 mm), read as uniform bounds, as consider parameters (constant over
    a run, so they are not averaged away as white noise would be), acting about the nominal pillar radius.
    The gyro: its white noise density, and a bias within one LSB as the sixth consider parameter (see
    ``NOMINAL_GYRO_NOISE_DENSITY``). Each wheel's radius and the track, within their tolerances, are
    consider parameters as well (the random-walk Q stays beside them): measured on the 5-minute
    turtlebot3_world tour (kinematic, datasheet, seeds 1-3, gyro fused) they took the NEES/3 from 1.80 /
    5.51 / 1.35 to 1.34 / 2.18 / 0.97 at an ATE of 4.5 / 10.4 / 4.6 mm (from 3.5 / 7.6 / 3.2 mm); without
    the gyro they had doubled the ATE (the heading the encoders give is what the track bias spoils)."""
    k = math.sqrt(3.0)
    return EKFConfig(
        motion_noise=nominal_motion_noise(),
        range_bias_std=(NOMINAL_RANGE_SCALE_TOL / k, NOMINAL_RANGE_OFFSET_TOL_M / k),
        range_bias_lever_m=LandmarkConfig().expected_radius_m,
        wheel_bias_std=(NOMINAL_WHEEL_RADIUS_TOL / k, NOMINAL_TRACK_TOL / k),
        gyro_noise_density=NOMINAL_GYRO_NOISE_DENSITY,
        gyro_bias_std=NOMINAL_GYRO_BIAS_TOL_RADPS / k,
    )


def nominal_landmark_config() -> LandmarkConfig:
    """The detector's R with its model-error floors (:class:`LandmarkConfig`'s defaults: the range scale and
    offset tolerances read as white noise as well). With the consider parameters this counts the range
    tolerances twice, which is conservative; measured on the 5-minute turtlebot3_world tour (kinematic, 5
    seeds, scan matching off), the fit floor alone collided in 2 of 5 harsh tours (range errors beyond
    the stated +-1 % the consider terms cannot cover), the floors kept all 5 clear (max ATE 0.043 m)
    at about the same datasheet NEES."""
    return LandmarkConfig()


def oracle_motion_noise(odometry: OdometryNoiseConfig, sensing: SensingProfile | None = None) -> MotionNoiseConfig:
    """Ablation: Q matched to the simulator's odometry error model (``noise_model="oracle"``). A non-ideal
    profile: its uniform wheel-radius bound as 1-sigma bound / sqrt(3) and its slip with half the
    acceleration and turning terms (typical driving); the ideal profile: the ``OdometryNoiseConfig``."""
    if sensing is not None and sensing.odometry is not None:
        o = sensing.odometry
        slip = o.slip_std + 0.5 * (o.slip_std_per_accel + o.slip_std_per_turn)
        return _wheel_space_noise(o.wheel_radius_bound / math.sqrt(3.0), slip)
    if not odometry.enabled:
        return MotionNoiseConfig(wheel_noise_frac=0.0, wheel_noise_var_per_rad=0.0)
    return _wheel_space_noise(odometry.wheel_scale_std, odometry.slip_std)


def oracle_gyro(sensing: SensingProfile | None) -> tuple[float, float]:
    """Ablation: (noise density, bias std) of the simulator's gyro (its per-sample noise at 200 Hz as a
    density, its uniform bias bound / sqrt(3)); the ideal profile's gyro is exact, so nothing is fused (0, 0)."""
    if sensing is None or sensing.odometry is None:
        return 0.0, 0.0
    o = sensing.odometry
    return o.imu_noise_std_radps / math.sqrt(IMU_RATE_HZ), o.imu_bias_bound_radps / math.sqrt(3.0)


def oracle_landmark_config(
    lidar: LidarConfig, sensing: SensingProfile | None = None, base: LandmarkConfig | None = None
) -> LandmarkConfig:
    """Ablation: the detector's range noise matched to the simulator's lidar model. A non-ideal profile:
    its reading of the precision band, and its range-scale, offset and pillar-radius bounds as uniform
    floors (bound / sqrt(3)); the ideal profile: the ``LidarConfig`` noise and no scale or radius floors
    (it has neither)."""
    b = base or LandmarkConfig()
    k = math.sqrt(3.0)
    radius = 0.0 if sensing is None else sensing.pillar_radius_bound_m / k
    if sensing is not None and sensing.lidar is not None:
        e = sensing.lidar
        return replace(
            b,
            range_noise="lds01",
            range_band_sigmas=e.precision_band_sigmas,
            range_floor_frac=e.range_scale_bound / k,
            range_floor_m=math.hypot(FIT_RANGE_FLOOR_M, e.range_offset_bound_m / k),
            radius_prior_std_m=radius,
        )
    b = replace(b, range_floor_m=FIT_RANGE_FLOOR_M, range_floor_frac=0.0, radius_prior_std_m=radius)
    if lidar.noise == "gaussian":
        return replace(b, range_noise="constant", range_noise_std_m=lidar.gaussian_std_m)
    if lidar.noise == "none":
        return replace(b, range_noise="constant", range_noise_std_m=max(lidar.resolution_m, 1e-3))
    return replace(b, range_noise="lds01", range_band_sigmas=3.0)


_NESTED: dict[str, type] = {"ekf_config": EKFConfig, "landmark_config": LandmarkConfig}


def _build(cls: type, value: Any, name: str) -> Any:
    """A config dataclass from itself or from a plain mapping (lists become tuples, nested configs too)."""
    if value is None or isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a {cls.__name__}, a mapping of its fields or None, got {value!r}")
    fields = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(value) - fields)
    if bad:
        raise ValueError(f"unknown {cls.__name__} field(s) {bad} in {name}; allowed: {sorted(fields)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
    if cls is EKFConfig and "motion_noise" in kw:
        kw["motion_noise"] = _build(MotionNoiseConfig, kw["motion_noise"], f"{name}.motion_noise")
    return cls(**kw)


@dataclass(frozen=True, slots=True)
class SlamSettings:
    """Everything the SLAM pipeline does (see :class:`navgym.slam.pipeline.SlamPipeline`).

    | field | default | meaning |
    |---|---|---|
    | ``pose_source`` | "ekf" | pose that maps the grid (and that the env observes): "ekf", "odom" or "gt" |
    | ``noise_model`` | "nominal" | Q and R from nominal values; "oracle" matches them to the simulator |
    | ``ekf_config`` / ``landmark_config`` | None | explicit filter / detector settings (None: per noise_model) |
    | ``grid_resolution_m`` / ``grid_margin_m`` | 0.05 / 0.5 | grid cell; margin around the world bounds |
    | ``real_grid_size_m`` | 20.0 | grid side centred on the start when there is no world (real robot) |
    | ``landmark_max_range_m`` | 2.5 | detections farther than this are dropped |
    | ``confirm_hits`` | 3 | associations that confirm a tentative landmark |
    | ``tentative_max_age_steps`` | 25 | a tentative landmark not confirmed within this many steps is pruned |
    | ``merge_prob`` | 0.99 | landmark pairs with D^2 < chi2.ppf(merge_prob, 2) are merged |
    | ``landmark_min_separation_m`` | 0.2 | ... and pairs closer than this (2 x (0.15 m - 0.05 m tolerance)) |
    | ``lost_nis_window`` / ``lost_nis_prob`` | 20 / 0.999 | lost if the mean of the last NIS values exceeds this band |
    | ``lost_after_steps`` | 150 | lost after this many steps without a localising update (map not empty) |
    | ``lost_inflation_xy_m`` / ``lost_inflation_rad`` | 0.25 / 0.1 | 1-sigma added to the pose when lost |
    | ``relocalise_radius_m`` | 0.8 | while lost, no new landmark within this distance of a confirmed one |
    | ``relocalise_prior_steps`` | 300 | lost longer than this (60 s) without a localising update: the estimate is |
    | | | no prior for re-localisation, a hypothesis must be unique over the whole map |
    | ``relocalise_steps`` | 3 | consecutive consistent localising steps that clear the lost flag |
    | ``relocalise_std_xy_m`` / ``_rad`` | 0.1 / 0.05 | 1-sigma of a re-localisation applied as a pose measurement |
    | ``deskew`` | "auto" | de-skew scans ("on", "off"; "auto": unless ``extras["scan_deskewed"]`` is True) |
    | ``scan_period_s`` | 0.2 | nominal lidar revolution (LDS-01 at 300 rpm) for the beam times |
    | ``scan_match`` | "auto" | fuse a scan-to-grid match (navgym.slam.scan_match) as a pose measurement: "on" every |
    | | | step; "auto" while the map has no confirmed landmark, or after ``scan_match_after_steps`` steps in a |
    | | | row without a landmark association (1 s; under harsh errors matches beside pillars did harm); "off" |
    | ``scan_match_after_steps`` | 5 | "auto": steps in a row without a landmark association before matching |
    | ``scan_match_floor_xy_m`` / ``_rad`` | 0.0144 / 0.0087 | 1-sigma added to a match's covariance: the map |
    | | | holds walls at 5 cm cell centres (0.05 / sqrt(12) m; 0.5 deg), an error shared by consecutive matches |
    | ``scan_match_rebuild_steps`` | 5 | frames between rebuilds of the matcher's distance table |
    | ``scan_match_gate_prob`` | 0.999 | a match whose NIS exceeds chi2.ppf(prob, 3) is not fused |
    | ``scan_match_hit_means`` | True | match against where in each occupied cell the scans' end points fell |
    | | | (navgym.slam.scan_match.HitMeans), not the cell centres |
    | ``deskew_wheel_accel_radps2`` | 75.8 | the wheels' acceleration limit (2.5 m/s^2 at the rim, Nav2's burger |
    | | | acc_lim_x) for the motion inside a period when de-skewing (navgym.slam.wheel_ramp); 0: constant rates |
    | ``gyro`` | "auto" | fuse the gyro's heading change in each prediction (navgym.slam.gyro) when the frame has |
    | | | a yaw rate and the filter a gyro noise figure; "off": encoders only |
    """

    pose_source: str = "ekf"
    noise_model: str = "nominal"
    ekf_config: EKFConfig | None = None
    landmark_config: LandmarkConfig | None = None
    grid_resolution_m: float = 0.05
    grid_margin_m: float = 0.5
    real_grid_size_m: float = 20.0
    landmark_max_range_m: float = 2.5
    confirm_hits: int = 3
    tentative_max_age_steps: int = 25
    merge_prob: float = 0.99
    landmark_min_separation_m: float = 0.2
    lost_nis_window: int = 20
    lost_nis_prob: float = 0.999
    lost_after_steps: int = 150
    lost_inflation_xy_m: float = 0.25
    lost_inflation_rad: float = 0.1
    relocalise_radius_m: float = 0.8
    relocalise_steps: int = 3
    relocalise_prior_steps: int = 300
    relocalise_std_xy_m: float = 0.1
    relocalise_std_rad: float = 0.05
    deskew: str = "auto"
    scan_match: str = "auto"
    scan_match_after_steps: int = 5
    scan_match_floor_xy_m: float = 0.05 / math.sqrt(12.0)
    scan_match_floor_rad: float = math.radians(0.5)
    scan_match_rebuild_steps: int = 5
    scan_match_gate_prob: float = 0.999
    scan_match_hit_means: bool = True
    scan_period_s: float = LIDAR_SCAN_PERIOD_S
    gyro: str = "auto"
    deskew_wheel_accel_radps2: float = MAX_WHEEL_ACCEL_RADPS2

    def __post_init__(self) -> None:
        if not isinstance(self.scan_match_hit_means, bool):
            raise ValueError(f"scan_match_hit_means must be a bool, got {self.scan_match_hit_means!r}")
        if self.gyro not in GYRO_MODES:
            raise ValueError(f"gyro must be one of {GYRO_MODES}, got {self.gyro!r}")
        if self.pose_source not in POSE_SOURCES:
            raise ValueError(f"pose_source must be one of {POSE_SOURCES}, got {self.pose_source!r}")
        if isinstance(self.scan_match, bool):  # the older boolean form: True = "on", False = "off"
            object.__setattr__(self, "scan_match", "on" if self.scan_match else "off")
        if self.scan_match not in SCAN_MATCH_MODES:
            raise ValueError(f"scan_match must be one of {SCAN_MATCH_MODES} (or a bool), got {self.scan_match!r}")
        if self.deskew not in ("auto", "on", "off"):
            raise ValueError(f"deskew must be 'auto', 'on' or 'off', got {self.deskew!r}")
        if self.noise_model not in NOISE_MODELS:
            raise ValueError(f"noise_model must be one of {NOISE_MODELS}, got {self.noise_model!r}")
        for name, cls in _NESTED.items():
            object.__setattr__(self, name, _build(cls, getattr(self, name), name))
        for name in (
            "grid_resolution_m",
            "real_grid_size_m",
            "landmark_max_range_m",
            "relocalise_radius_m",
            "scan_period_s",
            "relocalise_std_xy_m",
            "relocalise_std_rad",
            "landmark_min_separation_m",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        for name in (
            "grid_margin_m",
            "lost_inflation_xy_m",
            "lost_inflation_rad",
            "scan_match_floor_xy_m",
            "scan_match_floor_rad",
            "deskew_wheel_accel_radps2",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        for name in (
            "confirm_hits",
            "tentative_max_age_steps",
            "lost_nis_window",
            "lost_after_steps",
            "relocalise_steps",
            "relocalise_prior_steps",
            "scan_match_rebuild_steps",
            "scan_match_after_steps",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for name in ("merge_prob", "lost_nis_prob", "scan_match_gate_prob"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 < v < 1.0):
                raise ValueError(f"{name} must be in (0, 1), got {v!r}")

    # ---------------------------------------------------------------- construction from plain data
    @classmethod
    def field_names(cls) -> frozenset[str]:
        return field_names(cls)

    @classmethod
    def from_mapping(cls, base: SlamSettings | Mapping[str, Any] | None = None, **overrides: Any) -> SlamSettings:
        """``base`` (settings, or a mapping of fields with nested configs as mappings) with ``overrides``."""
        return from_mapping(cls, base, overrides, arg="settings", label="SLAM")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data (nested configs as dicts, tuples as lists) that ``from_mapping`` rebuilds."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name in _NESTED:
            if d[name] is not None:
                d[name] = dataclasses.asdict(d[name])
        return json.loads(json.dumps(d))

    # ---------------------------------------------------------------- the filter's noise
    def resolve(
        self,
        odometry: OdometryNoiseConfig | None = None,
        lidar: LidarConfig | None = None,
        sensing: str | SensingProfile | None = None,
    ) -> tuple[EKFConfig, LandmarkConfig]:
        """(EKFConfig, LandmarkConfig) the pipeline runs with. Explicit configs win; otherwise "nominal"
        uses the nominal values and ignores ``odometry`` / ``lidar`` / ``sensing``; "oracle" needs the
        simulator's error models (``sensing`` None: the ideal profile) and matches Q and R to them."""
        ekf, lm = self.ekf_config, self.landmark_config
        if self.noise_model == "nominal":
            return ekf or nominal_ekf_config(), lm or nominal_landmark_config()
        if odometry is None or lidar is None:
            raise ValueError("noise_model='oracle' needs the simulator's odometry and lidar error models")
        prof = None if sensing is None else resolve_sensing(sensing)
        density, bias = oracle_gyro(prof)
        ekf = ekf or EKFConfig(
            motion_noise=oracle_motion_noise(odometry, prof), gyro_noise_density=density, gyro_bias_std=bias
        )
        return ekf, lm or oracle_landmark_config(lidar, prof)

"""The models behind the sensing profiles (:mod:`navgym.robot.sensing`), shared by both simulators.

:class:`SimulatedSensors` is what a simulated backend holds: given true wheel angles, the true pose
track and true beam ranges, it returns what the encoders, the gyro and the LDS-01 report under one
:class:`~navgym.robot.sensing.SensingProfile`. The 'ideal' profile delegates to the models that existed
before profiles (:class:`~navgym.robot.sensor_models.EncoderModel`,
:func:`~navgym.robot.sensor_models.lidar_measure`) with the same random draws in the same order.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    HALF_TRACK_M,
    LIDAR_SCAN_PERIOD_S,
    MAX_WHEEL_ACCEL_RADPS2,
    TICK_TO_RAD,
    WHEEL_RADIUS_M,
)
from navgym.robot.scan_timing import PoseTrack, beam_times  # importable from here as before
from navgym.robot.sensing import (
    LidarErrors,
    OdometryErrors,
    SensingProfile,
    SensingTruth,
    check_compatible,
    draw_truth,
    resolve_sensing,
)
from navgym.robot.sensor_models import (
    LDS01_PRECISION_FAR_FRAC,
    LDS01_PRECISION_NEAR_M,
    LDS01_PRECISION_SWITCH_M,
    EncoderModel,
    LidarConfig,
    OdometryNoiseConfig,
    lidar_measure,
)

__all__ = [
    "IMU_RATE_HZ",
    "PoseTrack",
    "SimulatedSensors",
    "WheelOdometry",
    "beam_times",
    "imu_yaw_rate",
    "measure_scan",
    "mixed_pixels",
]

FloatArray = NDArray[np.float64]

IMU_RATE_HZ = 200.0  # Gazebo's tb3_imu update rate (facts section 7); the gyro noise is per sample
SLIP_REFERENCE_S = 0.2  # slip std is stated per 0.2 s step and rescaled so drift does not depend on dt


# ----------------------------------------------------------------------------- lidar
@numba.njit(cache=True)
def _mixed_kernel(r: FloatArray, u: FloatArray, jump_m: float, none_prob: float) -> FloatArray:
    nb = r.shape[0]
    out = r.copy()
    for i in range(nb):
        j = (i + 1) % nb
        a, b = r[i], r[j]
        fa, fb = math.isfinite(a), math.isfinite(b)
        if fa and fb:
            if abs(a - b) <= jump_m:
                continue
        elif fa == fb:  # neither side has a surface
            continue
        beam, other = (i, j) if u[0, i] < 0.5 else (j, i)
        own_r, other_r = r[beam], r[other]
        if u[2, i] < none_prob:
            out[beam] = np.inf
        elif math.isfinite(own_r) and math.isfinite(other_r):
            out[beam] = own_r + 0.5 * u[1, i] * (other_r - own_r)
        else:
            out[beam] = own_r
    return out


def mixed_pixels(true_ranges_m: FloatArray, u: FloatArray, errors: LidarErrors) -> FloatArray:
    """Mixed pixels at depth edges. ``u`` is (3, B) uniform [0, 1) draws (row k, column i: draw k for
    the edge between beams i and i+1).

    Each LDS-01 sample integrates over 1 degree of rotation (360 samples per turn at 1.8 kHz and 5 Hz),
    centred on its beam. A depth edge (adjacent true ranges differing by more than ``mixed_jump_m``, or
    a surface next to no surface) lies somewhere in the 1-degree gap between beams i and i+1; taking its
    position as uniform, beam i's sweep straddles it with probability 1/2 (else beam i+1's does), with
    a fraction U(0, 1/2) of the sweep on the other surface. The straddling beam reads no return with
    probability ``mixed_none_prob``, otherwise its own range moved that fraction toward the other one
    (unchanged when the other side has no surface). A beam straddling two edges takes the later one."""
    r = np.ascontiguousarray(true_ranges_m, dtype=np.float64)
    return _mixed_kernel(r, np.ascontiguousarray(u, dtype=np.float64), errors.mixed_jump_m, errors.mixed_none_prob)


@numba.njit(cache=True)
def _measure_kernel(
    r: FloatArray,
    u: FloatArray,
    noise: FloatArray,
    scale: float,
    offset_m: float,
    std_at_switch: FloatArray,
    far: FloatArray,
    config: FloatArray,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """The per-beam part of :func:`measure_scan` on the mixed-pixel ranges ``r``. ``std_at_switch`` =
    (switch range, near std, far std fraction); ``far`` = (p0, p_far, far start, max range);
    ``config`` = (resolution, min range, max range)."""
    nb = r.shape[0]
    scan = np.zeros(nb, dtype=np.float32)
    valid = np.zeros(nb, dtype=np.bool_)
    res, rmin, rmax = config[0], config[1], config[2]
    span = max(far[3] - far[2], 1e-9)
    for i in range(nb):
        ri = r[i]
        if not math.isfinite(ri):
            continue
        std = std_at_switch[1] if ri < std_at_switch[0] else std_at_switch[2] * ri
        m = scale * ri + offset_m + noise[i] * std  # accuracy bias, then precision noise
        if res > 0:
            m = np.round(m / res) * res
        p_drop = far[0] + far[1] * min(max((ri - far[2]) / span, 0.0), 1.0)
        if rmin <= m <= rmax and u[3, i] >= p_drop:
            scan[i] = m
            valid[i] = True
    return scan, valid


def measure_scan(
    true_ranges_m: FloatArray,
    rng: np.random.Generator,
    config: LidarConfig,
    errors: LidarErrors,
    truth: SensingTruth,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """True ranges (inf = nothing hit) -> (scan float32 with 0.0 = no return, valid): mixed pixels
    (:func:`mixed_pixels`), accuracy r' = scale r + offset (the episode's draws), precision noise
    (:meth:`LidarErrors.precision_std_m` at the true range), quantisation to ``config.resolution_m``,
    the range gate, dropouts (:meth:`LidarErrors.dropout_probability`). Draws a fixed number of
    variates per scan (5 per beam) whatever the geometry, so a seed gives the same draws everywhere."""
    r = np.ascontiguousarray(true_ranges_m, dtype=np.float64)
    u = rng.random((4, r.shape[0]))
    noise = np.asarray(rng.standard_normal(r.shape[0]), dtype=np.float64)
    r = _mixed_kernel(r, u, errors.mixed_jump_m, errors.mixed_none_prob)
    std, far, cfg = _kernel_params(errors, config)
    return _measure_kernel(r, u, noise, truth.range_scale, truth.range_offset_m, std, far, cfg)  # type: ignore[no-any-return]


@functools.lru_cache(maxsize=32)
def _kernel_params(errors: LidarErrors, config: LidarConfig) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The constant arrays ``_measure_kernel`` takes, per (frozen) error model and lidar config."""
    k = errors.precision_band_sigmas
    std = np.array([LDS01_PRECISION_SWITCH_M, LDS01_PRECISION_NEAR_M / k, LDS01_PRECISION_FAR_FRAC / k])
    far = np.array([errors.dropout_prob, errors.dropout_far_prob, errors.dropout_far_start_m, config.max_range_m])
    cfg = np.array([config.resolution_m, config.min_range_m, config.max_range_m])
    for a in (std, far, cfg):
        a.setflags(write=False)
    return std, far, cfg


# ----------------------------------------------------------------------------- odometry and IMU
class WheelOdometry:
    """Encoder ticks from true wheel angles under :class:`OdometryErrors` and one episode's truth.

    The simulators move the robot with the nominal wheel radius and track; the errors are applied to
    what the encoders report, so that dead reckoning with the nominal geometry relates to the true
    motion as on a robot whose wheels and track differ from nominal: with effective track k * nominal,
    the reported difference of the wheel increments is k times the true one (odometry turns k times too
    much); with effective radius s * nominal, a wheel reports its increment / s. Then each increment is
    scaled by 1 + slip (see :class:`OdometryErrors`)."""

    def __init__(self, errors: OdometryErrors) -> None:
        self.errors = errors
        self._truth = SensingTruth("datasheet")
        self._last_true = (0.0, 0.0)
        self._last_rate = (0.0, 0.0)
        self._reported = np.zeros(2)

    def reset(self, true_angles_rad: FloatArray, truth: SensingTruth) -> NDArray[np.int64]:
        self._truth = truth
        self._last_true = (float(true_angles_rad[0]), float(true_angles_rad[1]))
        self._last_rate = (0.0, 0.0)
        self._reported = np.zeros(2)
        return self.ticks()

    def slip_std(self, dl: float, dr: float, dt_s: float) -> tuple[float, float]:
        """Per-wheel slip std for true increments (dl, dr) over ``dt_s`` (rescaled to the step length)."""
        e = self.errors
        rl, rr = dl / dt_s, dr / dt_s
        yaw_rate = WHEEL_RADIUS_M * (rr - rl) / (2.0 * HALF_TRACK_M)  # eq. 3.19
        turn = e.slip_std + e.slip_std_per_turn * min(abs(yaw_rate) / FIRMWARE_MAX_ANGULAR_RADPS, 1.0)
        k = math.sqrt(SLIP_REFERENCE_S / dt_s)
        acc_l = min(abs(rl - self._last_rate[0]) / dt_s / MAX_WHEEL_ACCEL_RADPS2, 1.0)
        acc_r = min(abs(rr - self._last_rate[1]) / dt_s / MAX_WHEEL_ACCEL_RADPS2, 1.0)
        return (turn + e.slip_std_per_accel * acc_l) * k, (turn + e.slip_std_per_accel * acc_r) * k

    def update(self, true_angles_rad: FloatArray, dt_s: float, rng: np.random.Generator) -> NDArray[np.int64]:
        al, ar = float(true_angles_rad[0]), float(true_angles_rad[1])
        dl, dr = al - self._last_true[0], ar - self._last_true[1]
        self._last_true = (al, ar)
        sl, sr = self.slip_std(dl, dr, dt_s)
        self._last_rate = (dl / dt_s, dr / dt_s)
        mean, half = 0.5 * (dl + dr), 0.5 * (dr - dl)
        k = self._truth.track_scale  # reported difference = k x true difference
        scale_l, scale_r = self._truth.wheel_radius_scale
        z = rng.standard_normal(2)
        self._reported[0] += (mean - k * half) / scale_l * (1.0 + sl * z[0])
        self._reported[1] += (mean + k * half) / scale_r * (1.0 + sr * z[1])
        return self.ticks()

    def ticks(self) -> NDArray[np.int64]:
        return np.floor(self._reported / TICK_TO_RAD + 1e-9).astype(np.int64)


def imu_yaw_rate(
    dtheta_true_rad: float,
    dt_s: float,
    rng: np.random.Generator,
    errors: OdometryErrors | None,
    truth: SensingTruth,
) -> float:
    """Mean gyro yaw rate over a step [rad/s], as a driver averaging the OpenCR's readings would report:
    true dtheta / dt + the episode's bias + white noise (``imu_noise_std_radps`` per 200 Hz sample,
    averaged over dt * 200 samples). Without errors (ideal profile): the true mean rate, no draw."""
    true_rate = dtheta_true_rad / dt_s
    if errors is None:
        return float(true_rate)
    n = max(dt_s * IMU_RATE_HZ, 1.0)
    return float(true_rate + truth.imu_bias_radps + errors.imu_noise_std_radps / math.sqrt(n) * rng.standard_normal())


# ----------------------------------------------------------------------------- the backends' facade
class SimulatedSensors:
    """Encoders, gyro and LDS-01 of one simulated robot under a sensing profile.

    Per episode :meth:`reset` draws the :class:`SensingTruth`; per step :meth:`step_odometry` turns the
    true wheel angles and yaw change into ticks and a gyro rate, :meth:`beam_poses` gives the pose of
    every beam (None when the whole scan is taken at the period's end: the ideal profile or
    ``rotation_skew=False``) and :meth:`scan` turns true ranges into the reported scan."""

    def __init__(self, sensing: str | SensingProfile, lidar: LidarConfig, odometry: OdometryNoiseConfig) -> None:
        self.profile = resolve_sensing(sensing)
        check_compatible(self.profile, lidar, odometry)
        self.lidar = lidar
        self.odometry = odometry
        self._encoders = EncoderModel(odometry)
        self._wheels = WheelOdometry(self.profile.odometry) if self.profile.odometry is not None else None
        self.track = PoseTrack()
        self.truth = SensingTruth(self.profile.name)
        self._beam_offsets = beam_times(0.0, lidar.beams)  # beam times relative to the scan stamp

    @property
    def skewed(self) -> bool:
        """Whether each beam is taken at its own time over the revolution."""
        return self.profile.lidar is not None and self.profile.lidar.rotation_skew

    @property
    def scan_period_s(self) -> float:
        """The revolution the scan's beams were spread over [s] (0.0: all taken at the scan's stamp), a
        property of the simulated sensor as ``LidarGeometry.scan_period_s`` states it for a real one."""
        return LIDAR_SCAN_PERIOD_S if self.skewed else 0.0

    def reset(
        self,
        rng: np.random.Generator,
        nominal_radii_m: FloatArray,
        t_s: float,
        pose: FloatArray,
        true_angles_rad: FloatArray,
    ) -> NDArray[np.int64]:
        """Draw the episode's truth (``self.truth``), restart the pose track; return the first ticks."""
        self.truth = draw_truth(self.profile, rng, nominal_radii_m)
        self.track.reset(t_s, pose)
        if self._wheels is None:
            return self._encoders.reset(true_angles_rad, rng)
        return self._wheels.reset(true_angles_rad, self.truth)

    def step_odometry(
        self, true_angles_rad: FloatArray, dtheta_true_rad: float, dt_s: float, rng: np.random.Generator
    ) -> tuple[NDArray[np.int64], float]:
        """(ticks, gyro yaw rate [rad/s]) after a step of ``dt_s`` in which the body turned ``dtheta_true_rad``."""
        if self._wheels is None:
            ticks = self._encoders.update(true_angles_rad, rng)
        else:
            ticks = self._wheels.update(true_angles_rad, dt_s, rng)
        return ticks, imu_yaw_rate(dtheta_true_rad, dt_s, rng, self.profile.odometry, self.truth)

    def beam_poses(self, t_end_s: float) -> FloatArray | None:
        """(B, 3) pose of base_footprint when each beam was measured (scan stamped ``t_end_s``), or None."""
        if not self.skewed:
            return None
        return self.track.at(t_end_s + self._beam_offsets)

    def scan(
        self, true_ranges_m: FloatArray, rng: np.random.Generator
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        if self.profile.lidar is None:
            return lidar_measure(true_ranges_m, rng, self.lidar)
        return measure_scan(true_ranges_m, rng, self.lidar, self.profile.lidar, self.truth)

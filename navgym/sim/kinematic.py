"""A fast kinematic TurtleBot3: exact diff-drive integration, analytic lidar, no physics.

Same worlds, limits, collision rule and sensor error models as the PyBullet backend
(:mod:`navgym.sim.backend`), so RL and tests can run ~10x faster without changing what the agent sees.

Motion: the command is clamped as the OpenCR firmware does (|v| <= FIRMWARE_MAX_LINEAR_MPS,
|omega| <= FIRMWARE_MAX_ANGULAR_RADPS), turned into wheel rates by the inverse kinematics (eq. 3.17-3.18),
clamped per wheel to MAX_WHEEL_RADPS and reached with a bounded wheel acceleration
(MAX_WHEEL_ACCEL_RADPS2). Each substep integrates the wheel angles exactly (piecewise-linear rates)
and moves the body along the exact arc of the mean body twist (eq. 3.19, 3.21). The robot is a disc of
ROBOT_RADIUS_M: a substep that would bring its centre closer than that to an obstacle is cut at the
contact (bisection), the wheels stop and the frame reports ``collision=True``.

Pedestrians (reset option ``pedestrians``, :mod:`navgym.worlds.pedestrians`) walk their loops with sim
time: every substep checks the robot's disc against each walker at the substep's end (positions from
:class:`~navgym.worlds.pedestrians.PedestrianTable`, linear between substeps for the bisection), so one
walking into a robot at rest is a contact too, reported as ``extras["collision_with"] == "pedestrian"``.
The lidar sees them as cylinders at the scan's stamp (all beams of one scan see them at that instant,
as in the PyBullet backend).

Lidar: :class:`FastRayCaster` gives the same distances as :meth:`World.ray_cast` (same formulas, float64)
from precomputed segment/cylinder arrays in a numba kernel, after culling every segment and cylinder that
is out of range or (for a convex polygon seen from outside) back-facing. Under a sensing profile with
rotation skew (:mod:`navgym.robot.sensing`) each beam is cast from the pose at its own acquisition time,
read exactly off the integrator's arcs (the pose between two recorded pieces is the arc joining them);
:class:`~navgym.robot.sensing_models.SimulatedSensors` then applies the profile's error model, the same
object the PyBullet backend uses.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    HALF_TRACK_M,
    MAX_WHEEL_ACCEL_RADPS2,
    MAX_WHEEL_RADPS,
    ROBOT_RADIUS_M,
    SCAN_OFFSET_X_M,
    WHEEL_RADIUS_M,
)
from navgym.geometry import wrap_angle
from navgym.robot.backend import SensorFrame, Twist
from navgym.robot.sensing import SensingProfile
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.fast_raycast import FastRayCaster, Scene, clearance_kernel
from navgym.sim.reset_options import check_pedestrians_clear, check_world, parse_reset_options, start_pose
from navgym.sim.simulated import SimulatedSensing
from navgym.slam.motion import arc_pose
from navgym.worlds import World
from navgym.worlds.pedestrians import PedestrianTable

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]

_RAMP_PIECES = 8  # integration pieces per substep while a wheel accelerates
_CONTACT_BISECTIONS = 12  # substep fraction resolved to 2^-12: < 0.01 mm at full speed
_NO_WALKERS = np.zeros((1, 0, 2))  # the integrator's walker track when there are none
_NO_RADII = np.zeros(0)


# ----------------------------------------------------------------------------- motion helpers
def clamp_command(v_mps: float, omega_radps: float) -> tuple[float, float]:
    """Firmware clamps on cmd_vel, then the inverse kinematics (eq. 3.17-3.18) clamped per wheel.

    Returns the target wheel rates (left, right) [rad/s]."""
    v = min(max(v_mps, -FIRMWARE_MAX_LINEAR_MPS), FIRMWARE_MAX_LINEAR_MPS)
    w = min(max(omega_radps, -FIRMWARE_MAX_ANGULAR_RADPS), FIRMWARE_MAX_ANGULAR_RADPS)
    wl = (v - HALF_TRACK_M * w) / WHEEL_RADIUS_M  # eq. 3.17
    wr = (v + HALF_TRACK_M * w) / WHEEL_RADIUS_M  # eq. 3.18
    wl = min(max(wl, -MAX_WHEEL_RADPS), MAX_WHEEL_RADPS)
    wr = min(max(wr, -MAX_WHEEL_RADPS), MAX_WHEEL_RADPS)
    return wl, wr


@numba.njit(cache=True)
def ramp_wheel(rate_radps: float, target_radps: float, accel_radps2: float, dt_s: float) -> tuple[float, float]:
    """Move a wheel rate toward its target with bounded acceleration over ``dt_s``.

    Returns (new rate, exact angle increment over dt): the rate is piecewise linear in time."""
    diff = target_radps - rate_radps
    dv = accel_radps2 * dt_s
    if abs(diff) <= dv:
        tau = abs(diff) / accel_radps2 if accel_radps2 > 0 else 0.0
        return target_radps, 0.5 * (rate_radps + target_radps) * tau + target_radps * (dt_s - tau)
    new = rate_radps + math.copysign(dv, diff)
    return new, 0.5 * (rate_radps + new) * dt_s


@numba.njit(cache=True, inline="always")
def _walker_gap(px: float, py: float, walkers: FloatArray, radii: FloatArray, k: int, frac: float) -> float:
    """Smallest distance from (px, py) to a walker's surface, walkers at ``frac`` of the way from their
    positions ``walkers[k]`` to ``walkers[k + 1]`` (inf without walkers)."""
    best = np.inf
    for p in range(radii.shape[0]):
        wx = walkers[k, p, 0] + frac * (walkers[k + 1, p, 0] - walkers[k, p, 0])
        wy = walkers[k, p, 1] + frac * (walkers[k + 1, p, 1] - walkers[k, p, 1])
        d = math.sqrt((px - wx) ** 2 + (py - wy) ** 2) - radii[p]
        if d < best:
            best = d
    return best


@numba.njit(cache=True)
def _integrate_kernel(
    x: float,
    y: float,
    th: float,
    rl: float,
    rr: float,
    al: float,
    ar: float,
    tl: float,
    tr: float,
    dt: float,
    n: int,
    scene: Scene,
    track: FloatArray,
    walkers: FloatArray,
    radii: FloatArray,
) -> tuple[float, float, float, float, float, float, float, bool, int, bool]:
    """``n`` substeps of ``dt`` toward the wheel targets (tl, tr): pose, rates, angles, collided, the
    number of rows written to ``track`` ((n * _RAMP_PIECES + 1, 4): time since the step began, x, y,
    theta at the end of every constant-twist piece, so the pose between rows is the arc joining them), and
    whether the contact was with a walker. ``walkers`` (n + 1, P, 2) holds the P walkers' centres at the
    start of the step and at the end of every substep, ``radii`` (P,) their radii (P = 0: none)."""
    m = 0
    has_walkers = radii.shape[0] > 0
    for k in range(n):
        m0 = m
        if rl == tl and rr == tr:  # wheels at speed: one exact arc
            nrl, nrr, dl, dr = rl, rr, rl * dt, rr * dt
            nx, ny, nth = arc_pose(x, y, th, dl, dr)
            track[m, 0], track[m, 1], track[m, 2], track[m, 3] = (k + 1) * dt, nx, ny, nth
            m += 1
        else:  # accelerating: the twist varies, integrate in pieces (error ~ piece^2)
            nrl, nrr, dl, dr, nx, ny, nth = rl, rr, 0.0, 0.0, x, y, th
            for j in range(_RAMP_PIECES):
                nrl, pl = ramp_wheel(nrl, tl, MAX_WHEEL_ACCEL_RADPS2, dt / _RAMP_PIECES)
                nrr, pr = ramp_wheel(nrr, tr, MAX_WHEEL_ACCEL_RADPS2, dt / _RAMP_PIECES)
                nx, ny, nth = arc_pose(nx, ny, nth, pl, pr)
                dl, dr = dl + pl, dr + pr
                track[m, 0], track[m, 1], track[m, 2], track[m, 3] = (k + (j + 1) / _RAMP_PIECES) * dt, nx, ny, nth
                m += 1
        static_ok = clearance_kernel(nx, ny, scene) >= ROBOT_RADIUS_M
        walker_ok = not has_walkers or _walker_gap(nx, ny, walkers, radii, k, 1.0) >= ROBOT_RADIUS_M
        if static_ok and walker_ok:
            x, y, th, rl, rr, al, ar = nx, ny, nth, nrl, nrr, al + dl, ar + dr
            continue
        m = m0  # the substep is cut at the contact: its pieces are replaced by the contact pose
        # contact inside this substep: keep the largest collision-free fraction of it
        lo, hi = 0.0, 1.0
        for _ in range(_CONTACT_BISECTIONS):
            mid = 0.5 * (lo + hi)
            mx, my, _mth = arc_pose(x, y, th, mid * dl, mid * dr)
            ok = clearance_kernel(mx, my, scene) >= ROBOT_RADIUS_M
            if ok and has_walkers:
                ok = _walker_gap(mx, my, walkers, radii, k, mid) >= ROBOT_RADIUS_M
            if ok:
                lo = mid
            else:
                hi = mid
        # who was touched: whichever is nearer at the first pose found in contact (fraction hi)
        hx, hy, _hth = arc_pose(x, y, th, hi * dl, hi * dr)
        by_walker = has_walkers and _walker_gap(hx, hy, walkers, radii, k, hi) < clearance_kernel(hx, hy, scene)
        x, y, th = arc_pose(x, y, th, lo * dl, lo * dr)
        track[m, 0], track[m, 1], track[m, 2], track[m, 3] = (k + lo) * dt, x, y, th
        # the robot stops at contact
        return x, y, th, 0.0, 0.0, al + lo * dl, ar + lo * dr, True, m + 1, by_walker
    return x, y, th, rl, rr, al, ar, False, m, False


# ----------------------------------------------------------------------------- backend
class KinematicBackend(SimulatedSensing):
    """RobotBackend with exact diff-drive kinematics and an analytic lidar (no physics engine).

    ``substep_s`` is the integration step (acceleration limits and collisions are resolved at it);
    ``control_period_s`` is the default step duration. ``sensing`` picks the error profile
    (:mod:`navgym.robot.sensing`: "datasheet" by default, "ideal", "harsh" or a SensingProfile);
    ``sensing_truth`` holds what it drew for the episode (ground truth, for evaluation only). Frames
    carry ``pose_true`` unless :meth:`set_ground_truth_enabled` turned it off.
    """

    def __init__(
        self,
        world: World,
        *,
        lidar: LidarConfig | None = None,
        odometry: OdometryNoiseConfig | None = None,
        sensing: str | SensingProfile = "datasheet",
        control_period_s: float = 0.2,
        substep_s: float = 0.02,
    ) -> None:
        check_world(world)
        if not (math.isfinite(control_period_s) and control_period_s > 0):
            raise ValueError(f"control_period_s must be a finite positive number, got {control_period_s}")
        if not (math.isfinite(substep_s) and 0 < substep_s <= control_period_s):
            raise ValueError(f"substep_s must be in (0, control_period_s={control_period_s}], got {substep_s}")
        self.lidar = self._init_sensing(lidar, odometry, sensing)
        self.control_period_s = float(control_period_s)
        self.substep_s = float(substep_s)
        self._set_world(world)
        self.pedestrians = PedestrianTable.of(())
        self._walkers_xy = np.zeros((0, 2))  # the walkers' centres at the current stamp
        self._pose = np.zeros(3)
        self._rates = np.zeros(2)  # true wheel rates (left, right) [rad/s]
        self._angles = np.zeros(2)  # true wheel angles [rad]
        ang = self.lidar.angles_rad
        self._beam_cos, self._beam_sin = np.cos(ang), np.sin(ang)

    def _set_world(self, world: World) -> None:
        self.world = world
        self.caster = FastRayCaster(world)
        self._true_caster = self.caster  # the world with this episode's pillar radii

    # -------------------------------------------------------------- protocol
    @property
    def world_true(self) -> World:
        """The world as simulated this episode (pillar radii as drawn). GROUND TRUTH: for evaluation only."""
        return self._true_caster.world

    @property
    def pose(self) -> FloatArray:
        """True (x, y, theta) of base_footprint in the world (theta wrapped to (-pi, pi])."""
        return self._pose.copy()

    @property
    def wheel_angles_rad(self) -> FloatArray:
        """True wheel angles (left, right) [rad] since reset (what the encoders measure, before errors)."""
        return self._angles.copy()

    def pedestrian_positions(self) -> FloatArray:
        """(P, 2) centres of this episode's walkers now. GROUND TRUTH: for evaluation only."""
        return self._walkers_xy.copy()

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame:
        new_world, start, peds = parse_reset_options(options)
        if new_world is not None:
            if new_world is not self.world and peds is None:
                peds = PedestrianTable.of(())  # another world's walkers do not walk here
            self._set_world(new_world)
        if seed is not None or not self._ready:
            self._rng = np.random.default_rng(seed)
        pose = start_pose(self.world, start, self.caster.clearance)
        check_pedestrians_clear(pose, self.pedestrians if peds is None else peds, self.world)
        if peds is not None:
            self.pedestrians = peds
        self._walkers_xy = self.pedestrians.at(0.0)
        self._pose = np.array([pose[0], pose[1], wrap_angle(pose[2])])
        self._rates = np.zeros(2)
        self._angles = np.zeros(2)
        self._stamp_s = 0.0
        self._imu = 0.0
        self._ticks = self.sensors.reset(self._rng, self.world.cylinders[:, 2], 0.0, self._pose, self._angles)
        radii = self.sensors.truth.pillar_radii_m
        same = np.array_equal(radii, self.world.cylinders[:, 2])
        self._true_caster = self.caster if same else self.caster.with_cylinder_radii(radii)
        if not same:  # the robot moves among the drawn pillars: the start must clear them too
            clear = self._true_caster.clearance(self._pose[:2])
            if clear < ROBOT_RADIUS_M:
                self._ready = False
                raise ValueError(
                    f"start {tuple(float(v) for v in self._pose)} is {clear:.3f} m from a pillar of this episode's "
                    f"drawn radii in {self.world.name!r}; need >= ROBOT_RADIUS_M = {ROBOT_RADIUS_M}"
                )
        self._ready = True
        return self._frame(collision=False)

    def step(self, cmd: Twist, duration_s: float | None = None) -> SensorFrame:
        if not self._ready:
            raise RuntimeError("KinematicBackend.step() called before reset()")
        duration = self.control_period_s if duration_s is None else float(duration_s)
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration_s must be a finite positive number, got {duration_s}")
        v, w = float(cmd.v_mps), float(cmd.omega_radps)
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"command must be finite, got {cmd}")
        tl, tr = clamp_command(v, w)
        n = max(1, round(duration / self.substep_s))
        dt = duration / n
        c = self._true_caster
        track = np.empty((n * _RAMP_PIECES + 1, 4))
        walkers, radii = _NO_WALKERS, _NO_RADII
        if len(self.pedestrians):
            walkers = self.pedestrians.at_times(self._stamp_s + dt * np.arange(n + 1))
            radii = self.pedestrians.radii_m
            self._walkers_xy = walkers[-1]  # at the end of the step: what the scan sees
        x, y, th, rl, rr, al, ar, collided, m, by_walker = _integrate_kernel(  # type: ignore[call-arg]
            *self._pose, *self._rates, *self._angles, tl, tr, dt, n, c.scene, track, walkers, radii
        )
        dtheta = th - self._pose[2]  # theta is unwrapped inside the kernel
        if self.sensors.skewed:
            rows = track[:m]
            self.sensors.track.extend(self._stamp_s + rows[:, 0], rows[:, 1:])
            if collided:  # at rest from the contact to the end of the period
                self.sensors.track.extend(np.array([self._stamp_s + duration]), np.array([[x, y, th]]))
        self._pose = np.array([x, y, wrap_angle(th)])
        self._rates = np.array([rl, rr])
        self._angles = np.array([al, ar])
        self._stamp_s += duration
        self._ticks, self._imu = self.sensors.step_odometry(self._angles, dtheta, duration, self._rng)
        return self._frame(collision=collided, with_walker=by_walker)

    def stop(self) -> None:
        """Nothing to do: the simulated robot moves only inside :meth:`step`, by the command it is given."""

    def close(self) -> None:
        self._ready = False

    # -------------------------------------------------------------- sensors
    def scan_origin(self) -> FloatArray:
        """base_scan position in the world: pose (+) (SCAN_OFFSET_X_M, 0)."""
        c, s = math.cos(self._pose[2]), math.sin(self._pose[2])
        return np.array([self._pose[0] + c * SCAN_OFFSET_X_M, self._pose[1] + s * SCAN_OFFSET_X_M])

    def true_ranges(self) -> FloatArray:
        """Exact distances of every beam from base_scan at the current pose (inf beyond max range), in the
        world as simulated this episode."""
        c, s = math.cos(self._pose[2]), math.sin(self._pose[2])
        # beam direction = R(theta) (cos a_i, sin a_i)
        dx = c * self._beam_cos - s * self._beam_sin
        dy = s * self._beam_cos + c * self._beam_sin
        return self._true_caster.ray_cast_dirs(self.scan_origin(), dx, dy, self.lidar.max_range_m, self._scan_scene())

    def skewed_true_ranges(self, beam_poses: FloatArray) -> FloatArray:
        """Exact distance of beam i from base_scan at ``beam_poses[i]`` (x, y, theta of base_footprint)."""
        c = self._true_caster
        return c.ray_cast_poses(
            beam_poses, self._beam_cos, self._beam_sin, SCAN_OFFSET_X_M, self.lidar.max_range_m, self._scan_scene()
        )

    def _scan_scene(self) -> Scene:
        """The scene the lidar sees now: this episode's world plus every walker at the current stamp."""
        if not len(self.pedestrians):
            return self._true_caster.scene
        return self._true_caster.scene_with_cylinders(np.hstack([self._walkers_xy, self.pedestrians.radii_m[:, None]]))

    def _frame(self, *, collision: bool, with_walker: bool = False) -> SensorFrame:
        poses = self.sensors.beam_poses(self._stamp_s)
        ranges = self.true_ranges() if poses is None else self.skewed_true_ranges(poses)
        scan, valid = self.sensors.scan(ranges, self._rng)
        extras: dict[str, Any] = {
            "scan_stamp_s": self._stamp_s,
            "scan_period_s": self.sensors.scan_period_s,
            "ground_truth_sensing": self.sensors.truth,
        }
        if collision:
            extras["collision_with"] = "pedestrian" if with_walker else "obstacle"
        if len(self.pedestrians):
            extras["pedestrians_xy"] = self.pedestrian_positions()  # ground truth, for scoring
        return SensorFrame(
            ticks=self._ticks.copy(),
            scan=scan,
            valid=valid,
            stamp_s=self._stamp_s,
            collision=collision,
            pose_true=self._pose.copy() if self._gt_enabled else None,
            imu_yaw_rate_radps=self._imu,
            extras=extras,
        )

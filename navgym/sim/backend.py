"""PyBulletBackend: the TurtleBot3 Burger simulated in PyBullet behind the RobotBackend protocol.

One control period = ``duration_s * physics_hz`` physics steps. While the wheel setpoints ramp toward
the commanded speeds (bounded acceleration) the backend steps one physics step at a time and updates
the setpoints every step; once they reach the target it lets Bullet run ``substep_block`` steps per
call (same 1/physics_hz integration). Collisions are read from contact points between the robot and
the obstacles after every call. The lidar is cast at the end of the period; under a sensing profile
with rotation skew (:mod:`navgym.robot.sensing`) each beam is cast from the pose at its own acquisition
time, interpolated along the planar poses recorded after every physics call (the same
:class:`~navgym.robot.sensing_models.SimulatedSensors` as the kinematic backend then applies the errors).

Pedestrians (reset option ``pedestrians``, :mod:`navgym.worlds.pedestrians`): a pool of static prism bodies
built with the scene (:func:`~navgym.sim.scene.build_walkers`, before the engine state is saved, so
``restoreState`` keeps working) and moved before every physics call to where the walker is at the end
of it; the pool grows only when an episode needs more walkers of a radius than it holds (a rebuild, as
for a new world), so no body is created per step or per reset. Rays see them like any obstacle (all
beams of one scan at the scan's stamp, as in the kinematic backend); a contact with one is a collision,
``extras["collision_with"] == "pedestrian"``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.constants import MAX_WHEEL_ACCEL_RADPS2
from navgym.robot.backend import SensorFrame, Twist
from navgym.robot.sensing import SensingProfile
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.client import PhysicsConfig, Stepper, connect, reset_client, steps_per_period
from navgym.sim.lidar import SCAN_ORIGIN_M, PyBulletLidar, correct_pillar_ranges
from navgym.sim.reset_options import check_pedestrians_clear, check_world, parse_reset_options, start_pose
from navgym.sim.robot import TurtleBot3, ramp_toward, twist_to_wheel_speeds
from navgym.sim.scene import Scene, SceneConfig, build_scene, build_walkers
from navgym.sim.simulated import SimulatedSensing
from navgym.worlds import World
from navgym.worlds.pedestrians import PedestrianTable

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

SETTLE_STEPS = 12  # physics steps with the wheels held after a reset (the robot is spawned at rest)
CONTACT_DISTANCE_M = 1e-4  # a contact point this close (or penetrating) counts as a collision


class PyBulletBackend(SimulatedSensing):
    """RobotBackend on PyBullet (one DIRECT or GUI physics server per instance).

    ``physics_hz`` physics rate; ``control_period_s`` the default step duration (both durations must
    be integer multiples of 1/physics_hz, else ValueError). ``physics`` / ``scene`` tune the engine
    and the scene representation (defaults measured in ``benchmarks/bench_sim.py``). ``sensing`` picks
    the error profile ("datasheet" by default, "ideal", "harsh" or a SensingProfile); ``sensing_truth``
    holds what it drew for the episode (ground truth, for evaluation only). Drawn pillar radii reach the
    lidar only: contacts use the nominal pillars.
    """

    def __init__(
        self,
        world: World,
        *,
        lidar: LidarConfig | None = None,
        odometry: OdometryNoiseConfig | None = None,
        sensing: str | SensingProfile = "datasheet",
        physics_hz: float = 240.0,
        control_period_s: float = 0.2,
        gui: bool = False,
        physics: PhysicsConfig | None = None,
        scene: SceneConfig | None = None,
        merge_fixed_links: bool = True,
    ) -> None:
        check_world(world)
        base = physics or PhysicsConfig()
        self.physics = PhysicsConfig(
            physics_hz=float(physics_hz),
            solver_iterations=base.solver_iterations,
            cone_friction=base.cone_friction,
            substep_block=base.substep_block,
            gravity_mps2=base.gravity_mps2,
        )
        steps_per_period(control_period_s, self.physics.physics_hz, name="control_period_s")
        self.control_period_s = float(control_period_s)
        self.lidar_config = self._init_sensing(lidar, odometry, sensing)
        self.scene_config = scene or SceneConfig()
        self.gui = bool(gui)
        self._merge = merge_fixed_links
        self._client = connect(gui)
        self._closed = False
        self._scene: Scene | None = None
        self._robot: TurtleBot3 | None = None
        self._saved_state = -1
        self.pedestrians = PedestrianTable.of(())
        self._walker_pool: dict[float, tuple[int, ...]] = {}  # radius -> parked bodies (built with the scene)
        self._walker_ids: tuple[int, ...] = ()  # the body of each of this episode's walkers
        try:
            self._stepper = Stepper(self._client, self.physics)
            self._lidar = PyBulletLidar(self._client, self.lidar_config)
            self._build(world)
        except BaseException:
            self.close()  # do not leave a physics server running behind a half-built backend
            raise
        self._target = np.zeros(2)

    def _build(self, world: World, walkers: Counter[float] | None = None) -> None:
        """(Re)build the scene for ``world`` with a pool of ``walkers`` (radius -> count) parked walker
        bodies and park a settled robot outside it; the engine state is saved so every reset starts from
        the same state (same seed, same rollout, exactly)."""
        if self._scene is not None or self._robot is not None:
            # removeBody would leave the old world's collision shapes allocated until disconnect (+2.0 MB
            # per world change, benchmarks/bench_soak.py); resetSimulation frees bodies, shapes and states.
            if self._saved_state >= 0:
                self._client.removeState(self._saved_state)
            reset_client(self._client)
            self._stepper.apply()
            self._scene, self._robot, self._saved_state = None, None, -1
        self.world = world
        self._scene = build_scene(self._client, world, self.scene_config, visual=self.gui)
        radii = sorted((walkers or Counter()).elements())
        ids = build_walkers(self._client, radii, self.scene_config, visual=self.gui)
        pool: dict[float, list[int]] = {}
        for r, body in zip(radii, ids, strict=True):
            pool.setdefault(r, []).append(body)
        self._walker_pool = {r: tuple(b) for r, b in pool.items()}
        self._walker_ids = ()
        xmax, ymax = world.bounds[2], world.bounds[3]
        self._robot = TurtleBot3(self._client, (xmax + 1.0, ymax + 1.0, 0.0), merge_fixed_links=self._merge)
        for _ in range(SETTLE_STEPS):
            self._stepper.step_block(1)
        self._saved_state = self._client.saveState()
        self._ready = False

    # -------------------------------------------------------------- protocol
    @property
    def world_true(self) -> World:
        """The world as the lidar sees it this episode (drawn pillar radii). GROUND TRUTH: evaluation only."""
        radii = self.sensors.truth.pillar_radii_m
        if np.array_equal(radii, self.world.cylinders[:, 2]):
            return self.world
        cyl = self.world.cylinders.copy()
        cyl[:, 2] = radii
        return dataclasses.replace(self.world, cylinders=cyl)

    @property
    def pose(self) -> FloatArray:
        """True (x, y, yaw) of base_footprint in the world."""
        return self._require_robot().pose2d()

    @property
    def robot(self) -> TurtleBot3:
        return self._require_robot()

    @property
    def client_id(self) -> int:
        return int(self._client._client)

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame:
        """Place the robot at ``options["start"]`` (default: the world's) at rest and zero the encoders.

        ``options["world"]`` (a World) rebuilds the scene. Every reset restores the engine state saved
        after the build before teleporting, so the same seed replays the same rollout exactly."""
        self._require_open()
        new_world, start, peds = parse_reset_options(options)
        changed = new_world is not None and new_world is not self.world
        if changed and peds is None:
            peds = PedestrianTable.of(())  # another world's walkers do not walk here
        table = self.pedestrians if peds is None else peds
        need = Counter(float(r) for r in table.radii_m)
        have = Counter({r: len(b) for r, b in self._walker_pool.items()})
        if changed or any(need[r] > have[r] for r in need):
            self._build(new_world if new_world is not None else self.world, have | need)  # the pool only grows
        if seed is not None or not self._ready:
            self._rng = np.random.default_rng(seed)
        pose = start_pose(self.world, start)
        check_pedestrians_clear(pose, table, self.world)
        self.pedestrians = table
        taken: Counter[float] = Counter()
        ids = []
        for r in table.radii_m:
            ids.append(self._walker_pool[float(r)][taken[float(r)]])
            taken[float(r)] += 1
        self._walker_ids = tuple(ids)
        robot = self._require_robot()
        self._client.restoreState(self._saved_state)  # parks every walker body
        self._place_walkers(table.at(0.0))
        robot.teleport(pose[0], pose[1], pose[2])
        robot.set_wheel_speeds(np.zeros(2))
        self._target = np.zeros(2)
        for _ in range(SETTLE_STEPS):
            self._stepper.step_block(1)
        self._stamp_s = 0.0
        self._imu = 0.0
        self._ticks = self.sensors.reset(
            self._rng, self.world.cylinders[:, 2], 0.0, robot.pose2d(), robot.wheel_angles()
        )
        self._ready = True
        hit = self._in_contact()
        return self._frame(collision=hit is not None, collision_with=hit)

    def step(self, cmd: Twist, duration_s: float | None = None) -> SensorFrame:
        """Hold ``cmd`` for ``duration_s`` (default ``control_period_s``) and return the sensor frame."""
        self._require_open()
        if not self._ready:
            raise RuntimeError("PyBulletBackend.step() called before reset()")
        duration = self.control_period_s if duration_s is None else float(duration_s)
        n = steps_per_period(duration, self.physics.physics_hz)
        robot = self._require_robot()
        self._target = twist_to_wheel_speeds(float(cmd.v_mps), float(cmd.omega_radps))
        max_dv = MAX_WHEEL_ACCEL_RADPS2 * self.physics.dt_s  # per physics step
        block = self.physics.substep_block
        collided = False
        done = 0
        dt = self.physics.dt_s
        yaw0 = float(robot.pose2d()[2])
        times, poses = [], []
        walk = self.pedestrians.at_times(self._stamp_s + dt * np.arange(1, n + 1)) if self._walker_ids else None
        hit: str | None = None
        while done < n:
            cur = robot.wheel_command
            if np.any(cur != self._target):
                robot.set_wheel_speeds(ramp_toward(cur, self._target, max_dv))
                k = 1
            else:
                k = min(block, n - done)
            if walk is not None:  # each walker where it is at the end of this physics call
                self._place_walkers(walk[done + k - 1])
            self._stepper.step_block(k)
            done += k
            hit = hit or self._in_contact()
            collided = hit is not None
            times.append(self._stamp_s + done * dt)
            poses.append(robot.pose2d())
        track = np.array(poses)
        dyaw = np.remainder(np.diff(track[:, 2], prepend=yaw0) + np.pi, 2.0 * np.pi) - np.pi
        track[:, 2] = yaw0 + np.cumsum(dyaw)  # unwrapped: the yaw turned, however far
        if self.sensors.skewed:
            self.sensors.track.extend(np.array(times), track)
        self._stamp_s += duration
        self._ticks, self._imu = self.sensors.step_odometry(
            robot.wheel_angles(), float(track[-1, 2] - yaw0), duration, self._rng
        )
        return self._frame(collision=collided, collision_with=hit)

    def stop(self) -> None:
        """Nothing to do: the simulated robot moves only inside :meth:`step`, by the command it is given."""

    def close(self) -> None:
        """Disconnect the physics server (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._ready = False
        try:
            self._client.disconnect()
        except Exception:  # the server may already be gone (GUI window closed)
            logger.debug("pybullet client already disconnected", exc_info=True)

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            self.close()

    # -------------------------------------------------------------- sensors
    def true_ranges(self) -> FloatArray:
        """Exact distance of every beam from base_scan at the current pose (inf = no obstacle within max
        range), against this episode's pillar radii (as the kinematic backend's ``true_ranges``)."""
        p, r = self._require_robot().base_frame()
        ranges = self._lidar.true_ranges(p, r)
        return self._with_drawn_pillars(ranges, *self._lidar.rays(p, r))

    def _with_drawn_pillars(self, ranges: FloatArray, fr: FloatArray, to: FloatArray) -> FloatArray:
        cyl, radii = self.world.cylinders, self.sensors.truth.pillar_radii_m
        if not len(cyl) or np.array_equal(radii, cyl[:, 2]):
            return ranges
        return correct_pillar_ranges(ranges, fr, to, cyl, radii, self._lidar.cast, self.lidar_config.max_range_m)

    def scan_origin(self) -> FloatArray:
        """base_scan position (x, y, z) in the world."""
        p, r = self._require_robot().base_frame()
        return p + r @ SCAN_ORIGIN_M

    def pedestrian_positions(self) -> FloatArray:
        """(P, 2) centres of this episode's walkers now. GROUND TRUTH: for evaluation only."""
        return self.pedestrians.at(self._stamp_s)

    def _place_walkers(self, xy: FloatArray) -> None:
        for body, (x, y) in zip(self._walker_ids, xy, strict=True):
            self._client.resetBasePositionAndOrientation(body, [float(x), float(y), 0.0], [0.0, 0.0, 0.0, 1.0])

    def _in_contact(self) -> str | None:
        """What the robot touches: "obstacle" (the static world), "pedestrian", or None."""
        robot = self._require_robot()
        if self._scene is None:
            return None
        for what, bodies in (("obstacle", self._scene.obstacle_ids), ("pedestrian", self._walker_ids)):
            for body in bodies:
                pts = self._client.getContactPoints(bodyA=robot.body_id, bodyB=body)
                if any(pt[8] <= CONTACT_DISTANCE_M for pt in pts):
                    return what
        return None

    def _true_scan_ranges(self, p: FloatArray, r: FloatArray) -> FloatArray:
        """True range of every beam as the profile takes it: each from its own pose (rotation skew) or all
        from the end pose, against this episode's pillar radii."""
        poses = self.sensors.beam_poses(self._stamp_s)
        lid = self._lidar
        if poses is None and self.sensors.profile.pillar_radius_bound_m == 0.0:
            return lid.true_ranges(p, r)
        if poses is None:
            yaw = math.atan2(r[1, 0], r[0, 0])
            poses = np.broadcast_to(np.array([p[0], p[1], yaw]), (self.lidar_config.beams, 3))
        fr, to = lid.beam_rays(poses, p, r)
        return self._with_drawn_pillars(lid.cast(fr, to), fr, to)

    def _frame(self, *, collision: bool, collision_with: str | None = None) -> SensorFrame:
        robot = self._require_robot()
        p, r = robot.base_frame()
        if self.sensors.profile.lidar is None and self.sensors.profile.pillar_radius_bound_m == 0.0:
            scan, valid = self._lidar.scan(p, r, self._rng)  # the ideal model, exactly as before profiles
        else:
            scan, valid = self.sensors.scan(self._true_scan_ranges(p, r), self._rng)
        pose = np.array([p[0], p[1], math.atan2(r[1, 0], r[0, 0])]) if self._gt_enabled else None
        extras: dict[str, Any] = {
            "scan_stamp_s": self._stamp_s,
            "scan_period_s": self.sensors.scan_period_s,
            "ground_truth_sensing": self.sensors.truth,
        }
        if collision:
            extras["collision_with"] = collision_with or "obstacle"
        if self._walker_ids:
            extras["pedestrians_xy"] = self.pedestrian_positions()  # ground truth, for scoring
        return SensorFrame(
            ticks=self._ticks.copy(),
            scan=scan,
            valid=valid,
            stamp_s=self._stamp_s,
            collision=collision,
            pose_true=pose,
            imu_yaw_rate_radps=self._imu,
            extras=extras,
        )

    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("PyBulletBackend is closed")

    def _require_robot(self) -> TurtleBot3:
        if self._robot is None:
            raise RuntimeError("PyBulletBackend: call reset() first")
        return self._robot

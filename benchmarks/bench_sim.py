"""PyBullet backend speed against its own floor, and the scene-representation experiments.

Table 1: (a) the floor: a raw PyBullet loop of ``control_period * physics_hz`` ``stepSimulation``
calls + one 360-ray ``rayTestBatch`` per step in the same scene (robot driving, no navgym code in the
loop), for the default engine settings and for a naive set-up (Bullet's default 50 solver
iterations, friction cone, pillars as Bullet cylinders); (b) ``PyBulletBackend.step``; (c) the
ratio b/a (target <= 1.5x); (d) ``KinematicBackend.step`` if importable.
Table 2: per scene representation, the 360-ray cast time and the largest range error against
``World.ray_cast`` over several poses in turtlebot3_world.

Run: ``.venv/bin/python -m benchmarks sim``.
"""

from __future__ import annotations

import importlib.util
import time
from typing import Any

import numpy as np
import pybullet as pb

from benchmarks._timing import best_rate
from navgym.constants import HALF_TRACK_M, TICK_TO_RAD, WHEEL_RADIUS_M
from navgym.robot.backend import Twist
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.backend import PyBulletBackend
from navgym.sim.client import PhysicsConfig, connect
from navgym.sim.lidar import PyBulletLidar
from navgym.sim.scene import SCENE_GROUP, SceneConfig, build_scene, cylinder_radial_error_m
from navgym.worlds import World, turtlebot3_world

N_STEPS = 150
POSES = [(-2.0, -0.5, 0.0), (0.55, 0.55, 0.3), (-0.55, 0.3, 2.0), (1.6, -0.6, -1.0), (0.0, -1.7, 1.2)]


def _floor(backend: PyBulletBackend, n: int) -> float:
    """Raw loop in the backend's own scene: per env step, the physics steps + one ray batch."""
    c = backend._client
    body = backend.robot.body_id
    hz = backend.physics.physics_hz
    k = round(backend.control_period_s * hz)
    c.setPhysicsEngineParameter(fixedTimeStep=1.0 / hz, numSubSteps=1)
    backend._stepper._block = 1
    c.setJointMotorControlArray(body, backend.robot.wheel_joint_ids, pb.VELOCITY_CONTROL, targetVelocities=[3.0, 3.5])
    a = np.arange(360) * np.pi / 180.0
    o = np.array([*backend.world.default_start[:2], 0.182])
    fr = np.broadcast_to(o, (360, 3)).tolist()
    to = (o + 3.5 * np.stack([np.cos(a), np.sin(a), np.zeros(360)], 1)).tolist()

    def one() -> None:
        for _ in range(k):
            c.stepSimulation()
        c.rayTestBatch(fr, to, collisionFilterMask=SCENE_GROUP)

    return best_rate(one, n)


def _backend_rate(backend: PyBulletBackend | object, n: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    m = 3 * n  # best_rate runs 3 repeats
    vs, ws = rng.uniform(-0.1, 0.22, m), rng.uniform(-2.0, 2.0, m)
    cmds = [Twist(float(v), float(w)) for v, w in zip(vs, ws, strict=True)]
    backend.reset(seed=seed)  # type: ignore[attr-defined]
    it = iter(cmds)

    def one() -> None:
        f = backend.step(next(it))  # type: ignore[attr-defined]
        if f.collision:
            backend.reset()  # type: ignore[attr-defined]

    return best_rate(one, n)


def _speed_table() -> None:
    world = turtlebot3_world()
    naive = PhysicsConfig(solver_iterations=50, cone_friction=True)
    results: list[tuple[str, float, float]] = []
    for label, phys, scene in (
        ("naive (50 iters, cone, Bullet cylinders)", naive, SceneConfig(representation="primitive")),
        ("default (20 iters, pyramid, mesh scene)", PhysicsConfig(), SceneConfig()),
    ):
        b = PyBulletBackend(world, physics=phys, scene=scene)
        b.reset(seed=0)
        floor = _floor(b, N_STEPS)
        b.close()
        b = PyBulletBackend(world, physics=phys, scene=scene)
        rate = _backend_rate(b, N_STEPS)
        b.close()
        results.append((label, floor, rate))
    print("| set-up | (a) floor steps/s | (b) PyBulletBackend steps/s | (c) a/b slowdown (target <= 1.5x) |")
    print("|---|---|---|---|")
    for label, floor, rate in results:
        print(f"| {label} | {floor:.0f} | {rate:.0f} | {floor / rate:.2f}x |")
    print("\nsteps of 0.2 s (48 physics steps at 240 Hz); (b) random (v, omega) each step, reset on collision")
    pyb_rate = results[-1][2]
    if importlib.util.find_spec("navgym.sim.kinematic") is None:
        print("\n(d) KinematicBackend: navgym.sim.kinematic not importable, skipped")
        return
    from navgym.sim.kinematic import KinematicBackend

    kin = KinematicBackend(world)  # the default sensing profile ("datasheet")
    kr = _backend_rate(kin, N_STEPS * 10)
    kin.close()
    print(f"\n(d) KinematicBackend: {kr:.0f} steps/s = {kr / pyb_rate:.1f}x the PyBullet backend (target >= 10x)")
    kin = KinematicBackend(world, sensing="ideal")
    ki = _backend_rate(kin, N_STEPS * 10)
    kin.close()
    print(f'    sensing="ideal": {ki:.0f} steps/s; the default "datasheet" profile costs {ki / kr:.2f}x')


def _representation_table() -> None:
    world = turtlebot3_world()
    cfg = LidarConfig()
    print("\n| scene representation | 360-ray cast [ms] | range error vs World.ray_cast: max / p99 [mm] |", end="")
    print(" hit/miss disagreements | cylinder radial error bound [mm] |")
    print("|---|---|---|---|---|")
    variants: list[tuple[str, SceneConfig | None]] = [
        ("primitive: convex hulls + Bullet cylinders", SceneConfig(representation="primitive")),
        ("mesh, cylinders as 32-gons", SceneConfig(cylinder_segments=32)),
        ("mesh, cylinders as 96-gons", SceneConfig(cylinder_segments=96)),
        ("mesh, cylinders as 192-gons (default)", SceneConfig(cylinder_segments=192)),
        ("boxes in place of cylinders (reference)", None),
    ]
    for label, sc in variants:
        c = connect(False)
        if sc is None:
            boxed = type(world)(
                "boxes",
                tuple(world.polygons)
                + tuple(
                    np.array([[x - r, y - r], [x + r, y - r], [x + r, y + r], [x - r, y + r]])
                    for x, y, r in world.cylinders
                ),
                np.zeros((0, 3)),
                world.bounds,
                wall_height_m=world.wall_height_m,
            )
            build_scene(c, boxed, SceneConfig())
        else:
            build_scene(c, world, sc)
        lidar = PyBulletLidar(c, cfg)
        times: list[float] = []
        errs: list[float] = []
        mismatch = 0
        for x, y, th in POSES:
            cth, sth = np.cos(th), np.sin(th)
            rot = np.array([[cth, -sth, 0.0], [sth, cth, 0.0], [0.0, 0.0, 1.0]])
            pos = np.array([x, y, 0.0])
            for _ in range(20):
                t0 = time.perf_counter()
                r = lidar.true_ranges(pos, rot)
                times.append(time.perf_counter() - t0)
            origin = pos[:2] + rot[:2, :2] @ np.array([-0.032, 0.0])
            ref = world.ray_cast(origin, cfg.angles_rad + th, cfg.max_range_m)
            both = np.isfinite(r) & np.isfinite(ref)
            mismatch += int(np.sum(np.isfinite(r) != np.isfinite(ref)))
            errs.extend(np.abs(r[both] - ref[both]).tolist())
        c.disconnect()
        bound = (
            "-"
            if sc is None or sc.representation == "primitive"
            else f"{cylinder_radial_error_m(0.15, sc.cylinder_segments) * 1e3:.3f}"
        )
        e = np.asarray(errs) * 1e3
        t_ms = np.median(times) * 1e3
        print(f"| {label} | {t_ms:.3f} | {e.max():.2f} / {np.percentile(e, 99):.2f} | {mismatch} | {bound} |")


def dead_reckoning_drift(
    odometry: OdometryNoiseConfig, seed: int, minutes: float = 3.0, sensing: str = "ideal", **backend_kw: Any
) -> tuple[float, float, float]:
    """Drive a smooth random-looking path in an empty world for ``minutes``; integrate the encoder
    ticks with the nominal radius and track (eq. 3.19, 3.21). Returns (distance travelled [m], final
    position error [m], final heading error [rad])."""
    empty = World("empty", (), np.zeros((0, 3)), (-50.0, -50.0, 50.0, 50.0))
    b = PyBulletBackend(empty, odometry=odometry, sensing=sensing, **backend_kw)
    try:
        f = b.reset(seed=seed)
        odo = np.array(f.pose_true, dtype=np.float64)
        ticks = f.ticks.copy()
        prev = odo.copy()
        dist = 0.0
        phase = np.random.default_rng(seed).uniform(0, 2 * np.pi, 3)
        n = int(minutes * 60 / 0.2)
        for i in range(n):
            t = 0.2 * i
            v = 0.12 + 0.08 * np.sin(0.05 * t + phase[0])
            w = 0.8 * np.sin(0.11 * t + phase[1]) + 0.4 * np.sin(0.37 * t + phase[2])
            f = b.step(Twist(float(v), float(w)))
            dphi = (f.ticks - ticks) * TICK_TO_RAD
            ticks = f.ticks.copy()
            ds = WHEEL_RADIUS_M * (dphi[0] + dphi[1]) / 2.0  # eq. 3.19
            dth = WHEEL_RADIUS_M * (dphi[1] - dphi[0]) / (2.0 * HALF_TRACK_M)
            h = dth / 2.0
            chord = ds * (np.sin(h) / h if abs(h) > 1e-9 else 1.0)  # eq. 3.21 as a chord
            odo += [chord * np.cos(odo[2] + h), chord * np.sin(odo[2] + h), dth]
            dist += float(np.hypot(*(f.pose_true[:2] - prev[:2])))
            prev = np.asarray(f.pose_true)
        err = float(np.hypot(*(odo[:2] - prev[:2])))
        dth_err = float(np.angle(np.exp(1j * (odo[2] - prev[2]))))
        return dist, err, dth_err
    finally:
        b.close()


def _drift_table() -> None:
    print(
        "\n| odometry model | drive | distance [m] | final position error, mean / max over seeds [% of distance] |",
        end="",
    )
    print(" final heading error, mean / max [deg] |")
    print("|---|---|---|---|---|")
    seeds = (0, 1, 2, 3)
    for label, cfg, sensing in (
        ("none (physics only)", OdometryNoiseConfig(enabled=False), "ideal"),
        ('default OdometryNoiseConfig(), sensing="ideal"', OdometryNoiseConfig(), "ideal"),
        ('sensing="datasheet"', OdometryNoiseConfig(), "datasheet"),
        ('sensing="harsh"', OdometryNoiseConfig(), "harsh"),
    ):
        res = np.array([dead_reckoning_drift(cfg, s, sensing=sensing) for s in seeds])
        pct = 100 * res[:, 1] / res[:, 0]
        hdg = np.degrees(np.abs(res[:, 2]))
        print(
            f"| {label} | 3 min, {len(seeds)} seeds | {res[:, 0].mean():.1f} | {pct.mean():.2f} / {pct.max():.2f} |"
            f" {hdg.mean():.1f} / {hdg.max():.1f} |"
        )


def main() -> None:
    _speed_table()
    _representation_table()
    _drift_table()


if __name__ == "__main__":
    main()

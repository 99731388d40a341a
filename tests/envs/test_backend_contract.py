"""One contract every RobotBackend keeps (PyBullet sim, kinematic fake, real robot on the emulators).

To add a backend, append a :class:`BackendSpec` to ``SPECS``: a name, a factory building it for a world
(or ignoring the world on the real robot) and what it can do. Every test below then runs on it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from navgym.constants import LIDAR_BEAMS, LIDAR_MAX_RANGE_M, LIDAR_MIN_RANGE_M, TICK_TO_RAD, WHEEL_RADIUS_M
from navgym.robot.backend import RobotBackend, SensorFrame, Twist
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.sim.factory import make_backend
from navgym.worlds import World, turtlebot3_world
from tests.envs.helpers import pybullet_skip_reason, requires_pybullet


@dataclass(frozen=True)
class BackendSpec:
    name: str
    make: Callable[[World, LidarConfig, OdometryNoiseConfig], RobotBackend]
    simulated: bool = True  # has a world, accepts options["start"], frames carry pose_true
    skip_reason: str | None = None


def _named(name: str) -> Callable[[World, LidarConfig, OdometryNoiseConfig], RobotBackend]:
    return lambda world, lidar, odom: make_backend(name, world, lidar=lidar, odometry=odom)


SPECS = [
    BackendSpec("kinematic", _named("kinematic")),
    BackendSpec("pybullet", _named("pybullet"), skip_reason=pybullet_skip_reason()),
    # the real TurtleBot3Backend (dynamixel-sdk + pyserial) on wire-level emulators of the OpenCR and LDS-01
    BackendSpec(
        "real-emulated",
        lambda world, lidar, odom: importlib.import_module("navgym.envs.emulated").make_emulated_backend(
            world, lidar=lidar
        ),
        simulated=False,
    ),
]

START = (-2.0, -0.5, 0.0)  # turtlebot3_world's default start; 1 m of free floor ahead


def _params() -> list[object]:
    return [
        pytest.param(s, id=s.name, marks=pytest.mark.skip(reason=s.skip_reason) if s.skip_reason else ()) for s in SPECS
    ]


@pytest.fixture(params=_params())
def spec(request: pytest.FixtureRequest) -> BackendSpec:
    return request.param  # type: ignore[no-any-return]


@pytest.fixture
def backend(spec: BackendSpec) -> Iterator[RobotBackend]:
    b = spec.make(turtlebot3_world(), LidarConfig(), OdometryNoiseConfig())
    yield b
    b.close()


def _reset(spec: BackendSpec, b: RobotBackend, seed: int = 0) -> SensorFrame:
    return b.reset(seed=seed, options={"start": START} if spec.simulated else None)


def _check_frame(frame: SensorFrame, has_gt: bool) -> None:
    assert isinstance(frame, SensorFrame)
    assert frame.ticks.shape == (2,) and frame.ticks.dtype == np.int64
    assert frame.scan.shape == (LIDAR_BEAMS,) and frame.scan.dtype == np.float32
    assert frame.valid.shape == (LIDAR_BEAMS,) and frame.valid.dtype == np.bool_
    assert isinstance(frame.stamp_s, float) and isinstance(frame.collision, bool)
    # scan convention: 0.0 exactly where there is no return, else a range inside the sensor's limits
    assert np.all(frame.scan[~frame.valid] == 0.0)
    assert np.all((frame.scan[frame.valid] >= LIDAR_MIN_RANGE_M) & (frame.scan[frame.valid] <= LIDAR_MAX_RANGE_M))
    if has_gt:
        assert frame.pose_true is not None and frame.pose_true.shape == (3,)
        assert np.all(np.isfinite(frame.pose_true))
    else:
        assert frame.pose_true is None


def test_is_a_robot_backend(spec: BackendSpec, backend: RobotBackend) -> None:
    assert isinstance(backend, RobotBackend)
    assert isinstance(backend.has_ground_truth, bool)
    assert backend.has_ground_truth == spec.simulated
    assert (getattr(backend, "world", None) is not None) == spec.simulated


def test_frames_keep_the_conventions_and_ticks_grow_on_forward_drive(spec: BackendSpec, backend: RobotBackend) -> None:
    f0 = _reset(spec, backend)
    _check_frame(f0, backend.has_ground_truth)
    assert not f0.collision
    if spec.simulated:
        assert f0.stamp_s == 0.0
    prev = f0
    for k in range(1, 6):
        f = backend.step(Twist(0.15, 0.0), 0.2)
        _check_frame(f, backend.has_ground_truth)
        assert f.stamp_s > prev.stamp_s
        if spec.simulated:
            assert f.stamp_s == pytest.approx(0.2 * k)
        assert np.all(f.ticks >= prev.ticks)  # both wheels count up driving forward
        assert not f.collision
        prev = f
    moved = (prev.ticks - f0.ticks) * TICK_TO_RAD * WHEEL_RADIUS_M
    assert np.all(moved > 0)
    if spec.simulated:
        # 1 s at 0.15 m/s less the acceleration ramp (0.15 * 0.06 s / 2): 0.1455 m, ~2,900 ticks per wheel;
        # odometry errors (default model: a few percent) and physics keep it within 10 %
        assert np.all(np.abs(moved - 0.1455) < 0.1 * 0.1455)
    if backend.has_ground_truth:
        assert f0.pose_true is not None and prev.pose_true is not None
        travelled = np.hypot(*(prev.pose_true[:2] - f0.pose_true[:2]))
        assert travelled == pytest.approx(float(np.mean(moved)), rel=0.05)  # ticks agree with the motion


def test_ground_truth_can_be_switched_off(spec: BackendSpec, backend: RobotBackend) -> None:
    if not backend.has_ground_truth:
        pytest.skip("no ground truth to switch off")
    backend.set_ground_truth_enabled(False)  # type: ignore[attr-defined]
    assert _reset(spec, backend).pose_true is None
    assert backend.step(Twist(0.1, 0.0), 0.2).pose_true is None
    backend.set_ground_truth_enabled(True)  # type: ignore[attr-defined]
    assert backend.step(Twist(0.1, 0.0), 0.2).pose_true is not None


def test_same_seed_same_frames(spec: BackendSpec, backend: RobotBackend) -> None:
    if not spec.simulated:
        pytest.skip("a physical robot does not replay")

    def run() -> list[SensorFrame]:
        return [_reset(spec, backend, seed=11)] + [backend.step(Twist(0.1, 0.6), 0.2) for _ in range(5)]

    a, b = run(), run()
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.ticks, fb.ticks)
        np.testing.assert_array_equal(fa.scan, fb.scan)
        np.testing.assert_array_equal(fa.pose_true, fb.pose_true)


def test_start_pose_is_honoured(spec: BackendSpec, backend: RobotBackend) -> None:
    if not spec.simulated:
        pytest.skip("the real robot starts where it stands")
    f = backend.reset(seed=0, options={"start": (0.55, 0.55, 2.0)})
    assert f.pose_true is not None
    np.testing.assert_allclose(f.pose_true[:2], (0.55, 0.55), atol=2e-3)
    assert abs(np.remainder(f.pose_true[2] - 2.0 + np.pi, 2 * np.pi) - np.pi) < 1e-2


# ------------------------------------------------------------------------------ across backends
@requires_pybullet
@pytest.mark.parametrize("pose", [(-2.0, -0.5, 0.0), (0.55, 0.55, 2.0), (1.6, -0.4, -2.5)])
def test_kinematic_and_pybullet_see_the_same_scan(pose: tuple[float, float, float]) -> None:
    # Noise-free sensors from the same pose: every beam agrees within the LDS-01's own 1-sigma noise.
    world = turtlebot3_world()
    exact = LidarConfig(noise="none")
    lds = LidarConfig()
    scans = {}
    for name in ("kinematic", "pybullet"):
        b = make_backend(name, world, lidar=exact, odometry=OdometryNoiseConfig(enabled=False), sensing="ideal")
        try:
            f = b.reset(seed=0, options={"start": pose})
            assert f.pose_true is not None
            np.testing.assert_allclose(f.pose_true[:2], pose[:2], atol=2e-3)
            scans[name] = f
        finally:
            b.close()
    k, p = scans["kinematic"], scans["pybullet"]
    both = k.valid & p.valid
    tol = lds.noise_std(k.scan[both].astype(np.float64)) + exact.resolution_m
    assert np.all(np.abs(k.scan[both] - p.scan[both]) <= tol)
    # validity may differ only on beams whose range sits at a limit (within the tolerance of 3.5 m / 0.12 m)
    differ = k.valid != p.valid
    r = np.where(k.valid, k.scan, p.scan)[differ]
    near_limit = (np.abs(r - LIDAR_MAX_RANGE_M) <= lds.noise_std(np.array([LIDAR_MAX_RANGE_M]))[0]) | (
        np.abs(r - LIDAR_MIN_RANGE_M) <= 0.01
    )
    assert np.all(near_limit)

"""Pedestrians in both simulators: they walk with sim time, the lidar sees them where the motion model puts
them, and a contact with one is a collision that names them."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from navgym.constants import ROBOT_RADIUS_M
from navgym.envs.nav_env import NavConfig, NavEnv
from navgym.robot.backend import RobotBackend, Twist
from navgym.robot.sensor_models import LidarConfig
from navgym.scenarios.crowd import world_at
from navgym.sim.factory import make_backend
from navgym.worlds import World, make_world
from navgym.worlds.pedestrians import Pedestrian, positions_at

BACKENDS = ("kinematic", "pybullet")
LIDAR = LidarConfig(noise="none")  # exact ranges, quantised to 1 mm
START = (0.0, 0.0, 0.0)


def _hall() -> World:
    """An empty 8 x 8 m room (walls 4 m from the start, beyond the lidar's 3.5 m)."""

    def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)

    polys = (box(-4.2, -4.2, 4.2, -4.0), box(-4.2, 4.0, 4.2, 4.2), box(-4.2, -4.0, -4.0, 4.0), box(4.0, -4.0, 4.2, 4.0))
    return World("hall8", polys, np.zeros((0, 3)), bounds=(-4.2, -4.2, 4.2, 4.2), default_start=START)


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> Iterator[RobotBackend]:
    b = make_backend(request.param, _hall(), lidar=LIDAR, sensing="ideal")
    yield b
    b.close()


def _expected_ranges(backend: RobotBackend, peds: list[Pedestrian], t_s: float) -> np.ndarray:
    """Oracle: World.ray_cast (numpy) of the static world plus every walker frozen at ``t_s``."""
    pose = backend.pose  # type: ignore[attr-defined]
    origin = np.asarray(backend.scan_origin())[:2]  # type: ignore[attr-defined]
    world = world_at(backend.world, peds, t_s)
    return world.ray_cast(origin, pose[2] + LIDAR.angles_rad, LIDAR.max_range_m)


def test_a_crossing_walker_is_in_the_scan_where_the_model_puts_it(backend: RobotBackend) -> None:
    # walks along y 1.2 m ahead of the robot at rest: from (1.2, -2) to (1.2, 2) at 0.8 m/s
    peds = [Pedestrian(np.array([[1.2, -2.0], [1.2, 2.0]]), speed_mps=0.8, radius_m=0.25)]
    frame = backend.reset(seed=0, options={"start": START, "pedestrians": peds})
    static = _expected_ranges(backend, [], 0.0)
    seen_at: list[float] = []
    for _ in range(25):  # 5 s: the walker crosses the robot's front
        frame = backend.step(Twist(0.0, 0.0), 0.2)
        t = frame.stamp_s
        assert not frame.collision
        np.testing.assert_allclose(backend.pedestrian_positions(), positions_at(peds, t), atol=1e-9)  # type: ignore[attr-defined]
        want = _expected_ranges(backend, peds, t)
        got = np.where(frame.valid, frame.scan.astype(np.float64), np.inf)
        on_walker = np.isfinite(want) & (want < static - 0.01)  # beams the walker shadows
        # the walker's beams read its surface at the model's position (1 mm quantisation, 192-gon prism)
        np.testing.assert_allclose(got[on_walker], want[on_walker], atol=2.5e-3)
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
        if on_walker.any():
            xy = positions_at(peds, t)[0]
            seen_at.append(float(xy[1]))
            # the beams point at the walker: the mean bearing of its beams is the bearing of its centre
            pose = backend.pose  # type: ignore[attr-defined]
            origin = np.asarray(backend.scan_origin())[:2]  # type: ignore[attr-defined]
            bearing = math.atan2(xy[1] - origin[1], xy[0] - origin[0]) - pose[2]
            beams = LIDAR.angles_rad[on_walker]
            mean = math.atan2(np.sin(beams).mean(), np.cos(beams).mean())
            assert abs(mean - bearing) < math.radians(1.5)
    # seen throughout its crossing of the front, at y from about -2 to 2
    assert len(seen_at) >= 20 and min(seen_at) < -1.0 and max(seen_at) > 1.0


def test_a_walker_that_walks_into_the_robot_is_a_pedestrian_collision(backend: RobotBackend) -> None:
    # walks along -x straight at the robot at rest from 2 m ahead, 1 m/s: its surface reaches the robot's disc
    # (ROBOT_RADIUS_M) at t = (2 - 0.25 - ROBOT_RADIUS_M) / 1
    peds = [Pedestrian(np.array([[2.0, 0.0], [-3.0, 0.0]]), speed_mps=1.0, radius_m=0.25)]
    backend.reset(seed=0, options={"start": START, "pedestrians": peds})
    t_contact = 2.0 - 0.25 - ROBOT_RADIUS_M
    hit_t = None
    for _ in range(20):
        frame = backend.step(Twist(0.0, 0.0), 0.2)
        if frame.collision:
            hit_t = frame.stamp_s
            assert frame.extras["collision_with"] == "pedestrian"
            break
        assert "collision_with" not in frame.extras
    assert hit_t is not None, "the walker went through the robot"
    if isinstance(backend.world, World) and type(backend).__name__ == "KinematicBackend":
        # the disc model: the first step whose end is past the contact time, exactly
        assert hit_t == pytest.approx(math.ceil(t_contact / 0.2 - 1e-9) * 0.2)
    else:
        # the URDF's hull lies inside the disc (its front ~4 cm ahead of base_footprint): contact no earlier
        # than the disc's, and within the control period in which the walker's surface reaches the centre
        assert t_contact - 1e-9 <= hit_t <= (2.0 - 0.25) + 0.2


def test_driving_into_a_wall_is_an_obstacle_collision_even_with_walkers_around(backend: RobotBackend) -> None:
    far = [Pedestrian(np.array([[-2.0, 3.0], [2.0, 3.0]]), speed_mps=0.5)]  # never near the robot's path
    backend.reset(seed=0, options={"start": (3.5, -2.0, 0.0), "pedestrians": far})
    for _ in range(30):
        frame = backend.step(Twist(0.2, 0.0), 0.2)
        if frame.collision:
            assert frame.extras["collision_with"] == "obstacle"
            return
    pytest.fail("the robot drove through the wall at x = 4")


def test_walkers_restart_with_each_reset_and_leave_with_another_world(backend: RobotBackend) -> None:
    peds = [Pedestrian(np.array([[1.0, -2.0], [1.0, 2.0]]), speed_mps=1.0)]
    backend.reset(seed=0, options={"start": START, "pedestrians": peds})
    for _ in range(5):
        backend.step(Twist(0.0, 0.0), 0.2)
    backend.reset(seed=0)  # no key: the same walkers, back at their t = 0 positions
    np.testing.assert_allclose(backend.pedestrian_positions(), positions_at(peds, 0.0))  # type: ignore[attr-defined]
    tb3 = make_world("turtlebot3_world")
    backend.reset(seed=0, options={"start": tb3.default_start, "world": tb3})
    assert backend.pedestrian_positions().shape == (0, 2)  # type: ignore[attr-defined]
    frame = backend.step(Twist(0.0, 0.0), 0.2)
    assert "pedestrians_xy" not in frame.extras


def test_bad_pedestrian_options_fail_closed(backend: RobotBackend) -> None:
    with pytest.raises(ValueError, match="sequence of navgym Pedestrian"):
        backend.reset(seed=0, options={"pedestrians": "people"})
    with pytest.raises(ValueError, match=r"pedestrians\[1\] must be a navgym Pedestrian"):
        backend.reset(seed=0, options={"pedestrians": [Pedestrian(np.array([[1.0, 1.0], [2.0, 1.0]]), 1.0), (0, 0)]})
    on_start = Pedestrian(np.array([[0.2, 0.0], [2.0, 0.0]]), speed_mps=1.0)
    with pytest.raises(ValueError, match="pedestrian 0 starts at"):
        backend.reset(seed=0, options={"start": START, "pedestrians": [on_start]})
    in_wall = Pedestrian(np.array([[4.1, 0.0], [2.0, 0.0]]), speed_mps=1.0)
    with pytest.raises(ValueError, match="inside an obstacle"):
        backend.reset(seed=0, options={"start": START, "pedestrians": [in_wall]})


def test_pybullet_walkers_are_a_pool_built_once_not_bodies_per_step() -> None:
    b = make_backend("pybullet", _hall(), lidar=LIDAR, sensing="ideal")
    try:
        client = b._client  # type: ignore[attr-defined]
        two = [Pedestrian(np.array([[1.0, y], [1.0, -y]]), speed_mps=1.0) for y in (1.5, 2.5)]
        b.reset(seed=0, options={"start": START, "pedestrians": two})
        n = client.getNumBodies()
        for _ in range(3):
            b.reset(seed=0, options={"start": START, "pedestrians": two[::-1]})
            for _ in range(3):
                b.step(Twist(0.1, 0.0), 0.2)
        assert client.getNumBodies() == n  # same walkers: no body created by a reset or a step
        b.reset(seed=0, options={"start": START, "pedestrians": two[:1]})
        assert client.getNumBodies() == n  # fewer: the rest stay parked
        three = [*two, Pedestrian(np.array([[-1.0, 2.0], [-1.0, -2.0]]), speed_mps=1.0)]
        b.reset(seed=0, options={"start": START, "pedestrians": three})
        assert client.getNumBodies() == n + 1  # one more walker: the pool grows by one (a rebuild)
    finally:
        b.close()


def test_navenv_ends_the_episode_on_a_pedestrian_and_says_so() -> None:
    env = NavEnv("kinematic", "turtlebot3_world", config=NavConfig(sensing="ideal"))
    try:
        start = (-2.0, -0.5, 0.0)
        ped = Pedestrian(np.array([[-0.6, -0.5], [-3.0, -0.5001]]), speed_mps=1.0)
        _obs, info = env.reset(seed=0, options={"start": start, "goal": (-2.0, 0.5), "pedestrians": [ped]})
        for _ in range(20):
            _obs, _r, term, _trunc, info = env.step(np.zeros(2, dtype=np.float32))
            if term:
                break
        assert term and info["collision"] and info["collision_with"] == "pedestrian"
        assert not info["is_success"]
        with pytest.raises(ValueError, match="unknown reset option"):
            env.reset(seed=0, options={"walkers": [ped]})
    finally:
        env.close()

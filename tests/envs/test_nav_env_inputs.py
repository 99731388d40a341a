"""NavEnv fails closed on bad input: action types, starts/goals outside or unreachable, broken scans."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from navgym.envs.nav_env import NavEnv
from navgym.robot.backend import SensorFrame, Twist
from navgym.sim.kinematic import KinematicBackend
from navgym.worlds import World, make_world, sample_start_goal


@pytest.fixture
def env() -> Any:
    e = NavEnv(backend="kinematic", world="turtlebot3_world", sensing="ideal")
    e.reset(seed=0)
    yield e
    e.close()


@pytest.mark.parametrize(
    ("action", "match"),
    [
        ("0.1 0.2", "got a str"),
        ({"v": 0.1, "w": 0.0}, "got a dict"),
        (True, "got a bool"),
        ([True, False], "dtype bool"),
        (np.array([0.1 + 1j, 0.0]), "dtype complex128"),
        ([{"v": 1}, 2], "dtype object"),
    ],
)
def test_actions_that_only_look_numeric_are_refused(env: NavEnv, action: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_a_start_outside_the_world_is_named(env: NavEnv) -> None:
    xmin, ymin, xmax, _ymax = env.world.bounds  # type: ignore[union-attr]
    with pytest.raises(ValueError, match=r"start \(.*\) is outside 'turtlebot3_world'"):
        env.reset(options={"start": (xmax + 5.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match=r"outside 'turtlebot3_world'"):
        env.reset(options={"start": (xmin - 5.0, ymin - 5.0, 0.0), "goal": (0.0, 0.0)})


def test_a_goal_inside_an_obstacle_or_unreachable_is_named(env: NavEnv) -> None:
    world = env.world
    assert world is not None
    pillar = world.cylinders[0]
    with pytest.raises(ValueError, match="is inside an obstacle"):
        env.reset(options={"start": world.default_start, "goal": (pillar[0], pillar[1])})
    with pytest.raises(ValueError, match=r"goal .* is outside"):
        env.reset(options={"start": world.default_start, "goal": (50.0, 50.0)})
    # a reachable explicit pair still works
    ok_goal = sample_start_goal(world, np.random.default_rng(0), start=tuple(world.default_start))[1]
    env.reset(options={"start": world.default_start, "goal": tuple(ok_goal)})


def _two_sealed_rooms() -> World:
    """Two 2 x 2 m rooms side by side with a solid wall between them (no door)."""

    def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    walls = [box(-0.1, -0.1, 4.2, 0.0), box(-0.1, 2.0, 4.2, 2.1), box(-0.1, 0.0, 0.0, 2.0)]
    walls += [box(4.1, 0.0, 4.2, 2.0), box(2.0, 0.0, 2.1, 2.0)]
    return World("sealed", tuple(walls), np.zeros((0, 3)), (-0.1, -0.1, 4.2, 2.1), default_start=(1.0, 1.0, 0.0))


def test_a_goal_in_a_sealed_room_is_not_reachable() -> None:
    env = NavEnv(backend="kinematic", world=_two_sealed_rooms(), sensing="ideal")
    try:
        with pytest.raises(ValueError, match=r"goal \(3.000, 1.000\) is not reachable from start"):
            env.reset(options={"start": (1.0, 1.0, 0.0), "goal": (3.0, 1.0)})
        env.reset(options={"start": (1.0, 1.0, 0.0), "goal": (1.6, 1.5)})  # same room: fine
    finally:
        env.close()


def test_sample_start_goal_never_wraps_a_negative_index() -> None:
    world = make_world("turtlebot3_world")
    xmin, ymin, _xmax, _ymax = world.bounds
    with pytest.raises(ValueError, match="is outside"):
        sample_start_goal(world, np.random.default_rng(0), start=(xmin - 0.3, ymin - 0.3, 0.0))


class _BrokenScanBackend(KinematicBackend):
    """Returns NaN, inf, negative and too-long ranges on some beams (a faulty driver)."""

    def _broken(self, f: SensorFrame) -> SensorFrame:
        scan = f.scan.copy()
        scan[[0, 1, 2, 3]] = [np.nan, np.inf, -1.0, 99.0]
        valid = f.valid.copy()
        valid[[0, 1, 2, 3]] = True
        return dataclasses.replace(f, scan=scan, valid=valid)

    def reset(self, **kw: Any) -> SensorFrame:
        return self._broken(super().reset(**kw))

    def step(self, cmd: Twist, duration_s: float) -> SensorFrame:
        return self._broken(super().step(cmd, duration_s))


def test_a_broken_scan_still_lies_in_the_observation_space() -> None:
    backend = _BrokenScanBackend(make_world("turtlebot3_world"), sensing="ideal")
    env = NavEnv(backend=backend)
    try:
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert info["scan_beams_sanitised"] == 4
        assert obs["scan"][:4].tolist() == [0.0] * 4 and obs["valid"][:4].tolist() == [0] * 4
        obs, *_rest, info = env.step(np.zeros(2, dtype=np.float32))
        assert env.observation_space.contains(obs) and info["scan_beams_sanitised"] == 4
    finally:
        env.close()


def test_real_backend_fault_flags_reach_info() -> None:
    class _FlaggingBackend(KinematicBackend):
        def step(self, cmd: Twist, duration_s: float) -> SensorFrame:
            f = super().step(cmd, duration_s)
            return dataclasses.replace(f, extras={**f.extras, "opencr_reboot": True, "battery_low": False})

    env = NavEnv(backend=_FlaggingBackend(make_world("turtlebot3_world"), sensing="ideal"))
    try:
        env.reset(seed=0)
        *_rest, info = env.step(np.zeros(2, dtype=np.float32))
        assert info["opencr_reboot"] is True and info["battery_low"] is False
    finally:
        env.close()

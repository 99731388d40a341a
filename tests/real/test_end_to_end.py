"""End to end (issue 6): ``PlannerAgent`` on ``EKFNav`` (``make_ekf_nav``) over the real ``TurtleBot3Backend``
reaches a goal in ``turtlebot3_world``. The backend's dynamixel-sdk and pyserial code talk over two ptys to the
emulated OpenCR and LDS-01, whose wheels drive the kinematic plant through the world; one clock runs everything
faster than real time. The agent and the env see only ticks and scans; the test harness reads the plant's true
pose."""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from navgym.agents.planner_agent import PlannerAgent
from navgym.constants import ROBOT_RADIUS_M
from navgym.envs.emulated import emulated_robot
from navgym.envs.slam_wrapper import make_ekf_nav
from navgym.real.backend import TurtleBot3Backend
from navgym.real.clock import ScaledClock
from navgym.real.emulators.rig import EmulatedTurtleBot3

RATE = 2.0  # emulated s per wall s; all device timing scales. Under load, timing errors grow as RATE x scheduling delay
START = (-2.0, -0.5, 0.0)  # turtlebot3_world's default start: the pose the user declares, the map frame origin
GOAL = (-0.55, 0.55)  # 1.79 m away, through the gap between the pillars at (-1.1, -1.1) and (-1.1, 0)
MAX_STEPS = 150  # 30 s of robot time; the path is ~2 m at <= 0.21 m/s
TRUE_SLACK_M = 0.05  # the true final position may miss the success radius by the SLAM error, a few cm
THREADS = {"opencr-emulator", "lds01-emulator", "opencr-heartbeat", "lds01-reader"}


@pytest.fixture
def rig() -> Iterator[EmulatedTurtleBot3]:
    r = emulated_robot("turtlebot3_world", start=START, clock=ScaledClock(RATE)).start()
    try:
        yield r
    finally:
        r.stop()


@pytest.fixture
def env(rig: EmulatedTurtleBot3) -> Iterator[Any]:
    # EKFNav-v0's entry point on a ready backend (gym.make would deep-copy the backend in its spec)
    backend = TurtleBot3Backend(rig.backend_config(), clock=rig.clock)
    e = make_ekf_nav(backend=backend, world=None, start=START, goal=GOAL)
    try:
        yield e
    finally:
        e.close()  # zero velocity, torque off, heartbeat and lidar reader stopped (idempotent)


# real-time emulators in threads: run alone, after the parallel suite (see the Makefile)
pytestmark = pytest.mark.serial


def test_planner_agent_reaches_a_goal_on_ekf_slam_over_the_real_backend(env: Any, rig: EmulatedTurtleBot3) -> None:
    world = rig.world
    agent = PlannerAgent(planner="astar")
    obs, info = env.reset(seed=0)
    agent.reset(env, obs, info)
    true0 = rig.opencr.pose()
    assert true0 is not None and np.allclose(true0, START)
    assert info["judge"] == "slam"  # the wrapper's estimate judges from the first frame (NavEnv's PoseEstimator)
    ours = [t for t in threading.enumerate() if t.name in THREADS]  # emulators, heartbeat, lidar reader
    assert {t.name for t in ours} == THREADS
    min_clearance, terminated, truncated, steps = np.inf, False, False, 0
    while not (terminated or truncated) and steps < MAX_STEPS:
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        steps += 1
        true = rig.opencr.pose()
        assert true is not None
        min_clearance = min(min_clearance, float(world.clearance(true[:2])[0]))  # centre to the nearest obstacle
    assert terminated and not truncated, f"no verdict after {steps} steps (agent mode {agent.last_mode})"
    assert info["judge"] == "slam" and info["is_success"] and not info["collision"]
    assert info["collision_judge"] == "scan" and info["goal_distance_m"] <= 0.2  # NavConfig.goal_tolerance_m
    # the truth agrees: the robot is at the goal and never touched anything on the way
    true = rig.opencr.pose()
    assert true is not None
    true_error_m = float(np.hypot(*(true[:2] - np.asarray(GOAL))))
    est_error_m = float(np.hypot(*(info["pose_est"][:2] - true[:2])))
    why = f"true final error {true_error_m:.3f} m, SLAM error {est_error_m:.3f} m after {steps} steps"
    assert true_error_m <= 0.2 + TRUE_SLACK_M, why
    assert min_clearance > ROBOT_RADIUS_M
    # the SLAM estimate the verdict rests on is the true pose (the map frame is the declared start pose)
    assert est_error_m < TRUE_SLACK_M, why
    # the path really went through the wire-level drivers: one velocity write per step at least
    assert {"dynamixel_sdk", "serial"} <= set(sys.modules)
    assert len(rig.opencr.command_log) >= steps and rig.lds.revolutions_sent >= steps
    # the SLAM verdict stopped the robot at once, not only at close()
    stopped = rig.opencr.last_command
    assert stopped is not None and (stopped.linear_raw, stopped.angular_raw) == (0, 0) and rig.opencr.torque_enabled

    env.close()
    last = rig.opencr.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0) and not rig.opencr.torque_enabled
    rig.stop()
    assert rig.opencr._link.closed and rig.lds._link.closed
    assert not any(t.is_alive() for t in ours)

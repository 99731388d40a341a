"""TurtleBot3Real-v0 (NavEnv over TurtleBot3Backend) on the emulated robot, against the sim env's contract."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest

import navgym  # noqa: F401  (registers the ids)
from navgym.envs.emulated import emulated_robot
from navgym.envs.nav_env import NavEnv
from navgym.real import check
from navgym.real.clock import ScaledClock
from navgym.real.emulators.rig import EmulatedTurtleBot3
from navgym.robot.sensor_models import LidarConfig


@pytest.fixture
def rig(clock: ScaledClock) -> Iterator[EmulatedTurtleBot3]:
    r = emulated_robot("turtlebot3_world", start=(-2.0, -0.5, 0.0), clock=clock, lidar=LidarConfig(noise="none"))
    yield r.start()
    r.stop()


def test_registered_env_has_the_sim_spaces_and_info_keys(rig: EmulatedTurtleBot3) -> None:
    spec = gym.spec("TurtleBot3Real-v0")
    assert spec.nondeterministic and spec.entry_point == "navgym.envs.real_env:make_real_env"
    env = gym.make("TurtleBot3Real-v0", backend_config=rig.backend_config(), clock=rig.clock, goal=(1.0, 0.0))
    sim = NavEnv(backend="kinematic", world="turtlebot3_world")
    try:
        assert env.observation_space == sim.observation_space and env.action_space == sim.action_space
        obs, info = env.reset(seed=0)
        sobs, sinfo = sim.reset(seed=0)
        assert set(obs) == set(sobs) and obs in env.observation_space
        for k in obs:
            assert obs[k].dtype == sobs[k].dtype and obs[k].shape == sobs[k].shape
        sim_only = {"pose_true", "world_name"}  # ground truth exists only in simulation
        assert set(sinfo) - sim_only <= set(info) and not set(info) & sim_only
        assert info["judge"] == "odometry"
        obs, reward, _term, _trunc, info = env.step(np.array([0.1, 0.0], dtype=np.float32))
        _, _, _, _, sinfo = sim.step(np.array([0.1, 0.0], dtype=np.float32))
        assert obs in env.observation_space and isinstance(reward, float)
        assert set(sinfo) - sim_only <= set(info) and set(info["reward_terms"]) == set(sinfo["reward_terms"])
    finally:
        env.close()
        sim.close()
    last = rig.opencr.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0) and not rig.opencr.torque_enabled


def test_nav_env_drives_the_emulated_robot_through_the_world(rig: EmulatedTurtleBot3) -> None:
    from navgym.envs.real_env import make_real_env

    env = make_real_env(backend_config=rig.backend_config(), clock=rig.clock, goal=(0.6, 0.0))
    try:
        obs, _ = env.reset(seed=0)
        start = rig.opencr.pose()
        done, steps = False, 0
        while not done and steps < 20:
            obs, _, term, trunc, info = env.step(np.array([0.2, 0.0], dtype=np.float32))
            done, steps = term or trunc, steps + 1
        assert info["is_success"] and not info["collision"]
        # reaching the goal stopped the robot at once (no latched command until reset/close)
        last = rig.opencr.last_command
        assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0) and rig.opencr.torque_enabled
        assert start is not None
        assert 0.6 - info["goal_distance_m"] >= 0.4 - 1e-9  # stopped once inside the 0.2 m tolerance
        for _ in range(4):  # stand still long enough for a whole revolution from the final pose
            obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        x, y, th = rig.opencr.pose()  # type: ignore[misc]
        # the robot really moved the odometry's distance (both taken once it stands: the coast after the
        # verdict, as long as the host took to send the stop, is in both), and the scan shows the world from there
        assert x - start[0] == pytest.approx(0.6 - info["goal_distance_m"], abs=5e-3)
        ray = rig.world.ray_cast(
            (x - 0.032 * np.cos(th), y - 0.032 * np.sin(th)), th + np.deg2rad(np.arange(360.0)), 3.5
        )
        seen = obs["valid"].astype(bool) & np.isfinite(ray)
        assert seen.sum() > 100
        np.testing.assert_allclose(obs["scan"][seen], ray[seen], atol=1e-3)
    finally:
        env.close()


def test_real_check_cli_reports_board_and_lidar(rig: EmulatedTurtleBot3, capsys: pytest.CaptureFixture[str]) -> None:
    args = argparse.Namespace(opencr_port=rig.opencr.port, lidar_port=rig.lds.port, scans=2)
    assert check.run(args, clock=rig.clock) == 0
    out = capsys.readouterr().out
    assert "model 0x5000" in out and "firmware 5" in out and "battery 12.00 V" in out
    assert out.count("LDS-01 revolution") == 2 and "300.0 rpm" in out
    bad = argparse.Namespace(opencr_port="/dev/ttyNAVGYM_missing", lidar_port=rig.lds.port, scans=1)
    assert check.run(bad) == 1 and "does not exist" in capsys.readouterr().out


def test_real_modules_import_no_device_libraries_and_emulator_threads_stop(clock: ScaledClock) -> None:
    import subprocess
    import sys
    import threading

    code = (
        "import sys, navgym.envs.real_env, navgym.real.backend, navgym.real.check, navgym.real.emulators.rig\n"
        "print(','.join(m for m in ('dynamixel_sdk', 'serial') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "", r.stderr
    with EmulatedTurtleBot3(clock=clock) as rig:
        names = {t.name for t in threading.enumerate()}
        assert {"opencr-emulator", "lds01-emulator"} <= names
    assert rig.opencr._thread is None and rig.lds._thread is None
    assert not {"opencr-emulator", "lds01-emulator"} & {t.name for t in threading.enumerate()}

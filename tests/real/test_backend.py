"""TurtleBot3Backend against the emulated robot: frames, odometry, scans of the world, safety."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from navgym.constants import SCAN_OFFSET_X_M
from navgym.envs.emulated import emulated_robot
from navgym.real.backend import TurtleBot3Backend, _arc
from navgym.real.clock import ScaledClock
from navgym.real.emulators.plant import FixedScanPlant
from navgym.real.emulators.rig import EmulatedTurtleBot3
from navgym.real.errors import DeviceDisconnectedError, OpenCRCommError, RealRobotError, StaleScanError
from navgym.robot.backend import RobotBackend, Twist
from navgym.robot.sensor_models import LidarConfig

START = (-2.0, -0.5, 0.0)


@pytest.fixture
def rig(clock: ScaledClock) -> Iterator[EmulatedTurtleBot3]:
    r = emulated_robot("turtlebot3_world", start=START, clock=clock, lidar=LidarConfig(noise="none")).start()
    yield r
    r.stop()


@pytest.fixture
def backend(rig: EmulatedTurtleBot3) -> Iterator[TurtleBot3Backend]:
    b = TurtleBot3Backend(rig.backend_config(), clock=rig.clock)
    yield b
    b.close()


def test_frames_follow_the_contract_and_odometry_matches_the_emulated_motion(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    assert isinstance(backend, RobotBackend) and backend.has_ground_truth is False and backend.world is None
    f0 = backend.reset()
    assert f0.ticks.tolist() == [0, 0] and f0.ticks.dtype == np.int64 and f0.pose_true is None
    assert f0.scan.dtype == np.float32 and f0.valid.dtype == np.bool_ and f0.stamp_s == 0.0
    true0 = rig.opencr.pose()
    assert true0 is not None
    wheels0 = rig.plant.ticks.copy()  # the plant's true wheel angles as encoder counts
    pose, prev = true0.copy(), f0
    assert f0.imu_yaw_rate_radps is None  # no interval yet
    for cmd in [Twist(0.15, 0.4)] * 6 + [Twist(0.1, -1.2)] * 4 + [Twist(0.0, 0.0)] * 2:  # stop, then compare
        f = backend.step(cmd, 0.2)
        assert f.stamp_s > prev.stamp_s and not f.collision and f.pose_true is None
        before = pose[2]
        pose = _arc(pose, f.ticks - prev.ticks)
        # the gyro's mean rate (the OpenCR's integrated orientation) over the frame interval: the same turn
        # the encoders saw, to the read-timing jitter of the emulated link
        assert f.imu_yaw_rate_radps is not None
        turned = math.remainder(pose[2] - before, 2 * math.pi)
        assert abs(f.imu_yaw_rate_radps * (f.stamp_s - prev.stamp_s) - turned) < 0.01 + 0.1 * abs(turned)
        prev = f
    true = rig.opencr.pose()
    assert true is not None and np.hypot(*(true[:2] - true0[:2])) > 0.2
    # the reported ticks are the wheels' true rotation since reset, exactly (whatever the host's timing)
    assert (f.ticks - f0.ticks).tolist() == (rig.plant.ticks - wheels0).tolist()
    # dead reckoning from the reported ticks reproduces the emulated motion to tick quantisation
    assert np.hypot(*(pose[:2] - true[:2])) < 2e-3 and abs(pose[2] - true[2]) < 2e-3


def test_reset_rezeroes_odometry_without_moving(backend: TurtleBot3Backend, rig: EmulatedTurtleBot3) -> None:
    backend.reset()
    for _ in range(3):
        backend.step(Twist(0.2, 0.0), 0.2)
    backend.step(Twist(0.0, 0.0), 0.2)
    before = rig.opencr.pose()
    f = backend.reset(options={"start": (5.0, 5.0, 1.0)})  # a declared start never teleports
    after = rig.opencr.pose()
    assert f.ticks.tolist() == [0, 0]
    assert before is not None and after is not None and np.hypot(*(after[:2] - before[:2])) < 1e-3


def test_stationary_scan_is_the_world_seen_from_the_true_pose(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    backend.reset()
    backend.step(Twist(0.1, 0.8), 0.4)
    backend.step(Twist(0.0, 0.0), 0.6)  # standing: the next revolutions are taken from one pose
    f = backend.step(Twist(0.0, 0.0), 0.4)
    x, y, th = rig.opencr.pose()  # type: ignore[misc]
    origin = (x + SCAN_OFFSET_X_M * math.cos(th), y + SCAN_OFFSET_X_M * math.sin(th))
    true = rig.world.ray_cast(origin, th + np.deg2rad(np.arange(360.0)), 3.5)
    expect_valid = np.isfinite(true) & (true >= 0.12)
    np.testing.assert_array_equal(f.valid, expect_valid)
    np.testing.assert_allclose(f.scan[f.valid], true[expect_valid], atol=1e-3)  # integer millimetres
    assert f.valid.sum() > 100 and f.extras["lidar_rpm"] == pytest.approx(300.0)
    # the scan is already in the frame pose: the SLAM pipeline must not de-skew it again
    assert f.extras["scan_deskewed"] is True and f.extras["scan_period_s"] == pytest.approx(0.2)


def test_commands_are_clamped_to_the_burger_limits(backend: TurtleBot3Backend, rig: EmulatedTurtleBot3) -> None:
    backend.reset()
    backend.step(Twist(0.5, -9.0), 0.2)
    last = rig.opencr.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (21, -263)  # 0.2108 m/s, 2.635 rad/s


def test_obstacle_inside_the_radius_is_a_collision_and_stops(clock: ScaledClock) -> None:
    ranges = np.full(360, 2.0)
    ranges[[0, 1, 359]] = 0.14  # 0.108 m ahead of base_footprint: inside 0.105 + 0.02
    with EmulatedTurtleBot3(FixedScanPlant(ranges), clock=clock) as rig:
        b = TurtleBot3Backend(rig.backend_config(), clock=clock)
        try:
            b.reset()
            f = b.step(Twist(0.1, 0.0), 0.2)
            assert f.collision and f.extras["collision_source"] == "scan"
            last = rig.opencr.last_command
            assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
        finally:
            b.close()


@pytest.mark.parametrize("fault", ["unplug", "stop_streaming"])
def test_lidar_loss_mid_episode_raises_and_the_last_command_is_zero(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3, fault: str
) -> None:
    backend.reset()
    backend.step(Twist(0.15, 0.0), 0.2)
    if fault == "unplug":
        rig.lds.unplug()
    else:
        rig.lds._spinning.clear()  # the sensor stalls without an error
    with pytest.raises((DeviceDisconnectedError, StaleScanError), match=r"LDS-01 on /dev/pts/\d+"):
        for _ in range(10):
            backend.step(Twist(0.15, 0.0), 0.2)
    last = rig.opencr.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
    assert rig.opencr.torque_log[-1][1] is False and backend.closed
    with pytest.raises(RealRobotError, match="closed"):
        backend.step(Twist(0.0, 0.0), 0.2)


def test_opencr_unplugged_mid_episode_raises_and_the_watchdog_stops_the_wheels(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    backend.reset()
    backend.step(Twist(0.15, 0.0), 0.2)
    rig.opencr.unplug()
    with pytest.raises(DeviceDisconnectedError, match=r"OpenCR on /dev/pts/\d+ disconnected"):
        backend.step(Twist(0.15, 0.0), 0.2)
    assert backend.closed and backend.last_command == Twist(0.0, 0.0)
    rig.clock.sleep(0.7)
    assert rig.opencr.watchdog_trips and np.all(rig.opencr.wheel_units == 0)


class _InterruptingClock(ScaledClock):
    def __init__(self, rate: float, after: int) -> None:
        super().__init__(rate)
        self.after = after

    def sleep(self, duration_s: float) -> None:
        self.after -= 1
        if self.after == 0:
            raise KeyboardInterrupt
        super().sleep(duration_s)


def test_keyboard_interrupt_in_a_step_stops_then_disables_torque(clock: ScaledClock) -> None:
    with EmulatedTurtleBot3(clock=clock) as rig:
        b = TurtleBot3Backend(rig.backend_config(), clock=_InterruptingClock(clock.rate, after=2))
        b.reset()
        b.step(Twist(0.1, 0.2), 0.2)
        with pytest.raises(KeyboardInterrupt):
            b.step(Twist(0.1, 0.2), 0.2)
        assert b.closed
        b.close()  # idempotent
        last = rig.opencr.last_command
        assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
        t_torque, torque = rig.opencr.torque_log[-1]
        assert torque is False and last.t_s <= t_torque


def test_drive_home_returns_to_the_session_origin(clock: ScaledClock) -> None:
    fast = clock  # 2x: at 4x a 125 ms scheduling hiccup on a loaded host would already trip the 0.5 s watchdog
    with EmulatedTurtleBot3(clock=fast) as rig:
        # the fixed-scan plant's lidar sees one scan wherever the robot goes: a frozen lidar by design
        b = TurtleBot3Backend(rig.backend_config(home_tolerance_m=0.02, frozen_scan_steps=None), clock=fast)
        try:
            b.reset()
            for cmd in [Twist(0.2, 0.0)] * 5 + [Twist(0.0, 1.5)] * 3:
                b.step(cmd, 0.2)
            away = rig.opencr.pose()
            assert away is not None and np.hypot(*away[:2]) > 0.15
            f = b.reset(options={"drive_home": True})
            home = rig.opencr.pose()
            assert home is not None and np.hypot(*home[:2]) < 0.025
            assert abs(np.angle(np.exp(1j * home[2]))) < 0.04  # heading back to 0 (the plant's angle is unwrapped)
            assert f.ticks.tolist() == [0, 0]
        finally:
            b.close()


def test_comm_timeout_mid_episode_stops_the_robot_and_raises(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    backend.reset()
    backend.step(Twist(0.15, 0.0), 0.2)
    rig.opencr.inject_reply_fault("drop", backend.config.opencr.max_retries + 1)  # the next read never answers
    with pytest.raises(OpenCRCommError, match="state block failed"):
        backend.step(Twist(0.15, 0.0), 0.2)
    last = rig.opencr.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
    assert rig.opencr.torque_log[-1][1] is False and backend.closed


def test_default_config_zeroes_a_stale_command_after_one_second(clock: ScaledClock) -> None:
    import dataclasses

    from navgym.real.backend import TurtleBot3BackendConfig

    with EmulatedTurtleBot3(clock=clock) as rig:
        default = TurtleBot3BackendConfig()  # only the ports and the link timing of the emulator changed
        emu_link = rig.backend_config().opencr
        cfg = dataclasses.replace(
            default,
            opencr=dataclasses.replace(
                default.opencr, port=emu_link.port, rx_timeout_ms=emu_link.rx_timeout_ms, max_retries=5
            ),
            lidar=dataclasses.replace(default.lidar, port=rig.lds.port),
        )
        b = TurtleBot3Backend(cfg, clock=clock)
        try:
            b.reset()
            b.step(Twist(0.1, 0.0), 0.2)  # then the host stops stepping (a stalled agent)
            sent = rig.opencr.last_command
            assert sent is not None and sent.linear_raw == 10
            clock.sleep(2.0)
            zero = rig.opencr.last_command
            assert zero is not None and (zero.linear_raw, zero.angular_raw) == (0, 0)
            waited = zero.t_s - sent.t_s
            # never before the 1 s timeout; after it within the heartbeat period (0.1 s) plus scheduling slack
            assert 1.0 <= waited <= 1.45, waited
            assert b.opencr.stats.command_timeouts == 1 and not b.closed
        finally:
            b.close()


@pytest.mark.parametrize("min_beams", [1, 2, 5])
def test_scan_collision_needs_exactly_min_beams_inside_the_radius(min_beams: int) -> None:
    from navgym.real.backend import scan_collision
    from navgym.real.lds01 import LidarScan

    radius = 0.125
    inside_r = radius - SCAN_OFFSET_X_M - 0.005  # beam 0 points forward: base_footprint distance = r + offset
    for n, expect in ((min_beams - 1, False), (min_beams, True)):
        r = np.full(360, 2.0, dtype=np.float32)
        r[:n] = inside_r
        scan = LidarScan(r, np.ones(360, bool), np.zeros(360, np.uint16), 300.0, 0.0, 0)
        assert scan_collision(scan, radius, min_beams) is expect, (n, min_beams)
    # an invalid (no-return) beam never counts
    r = np.full(360, 2.0, dtype=np.float32)
    r[:min_beams] = inside_r
    valid = np.ones(360, bool)
    valid[0] = False
    assert not scan_collision(LidarScan(r, valid, np.zeros(360, np.uint16), 300.0, 0.0, 0), radius, min_beams)

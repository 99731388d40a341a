"""``navgym real check``: bring-up check of a physical TurtleBot3 (this is CLI output, hence print).

Pings the OpenCR (model, firmware), prints battery, IMU and encoder readings, spins the LDS-01 for
``--scans`` revolutions and prints per-revolution statistics, then stops both devices. Exit code 0 if
everything answered within its limits, 1 otherwise (the error says what to fix): a battery below the
cut-off or a lidar far from 300 rpm fails the check, a battery below the low-battery level is a warning.
"""

from __future__ import annotations

import argparse
import logging
from typing import Any

import numpy as np

from navgym.real.backend import TurtleBot3BackendConfig
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.errors import RealRobotError
from navgym.real.lds01 import LDS01, LDS01Config
from navgym.real.opencr import OpenCR, OpenCRConfig

log = logging.getLogger(__name__)


def run(args: argparse.Namespace | Any, *, clock: Clock | None = None) -> int:
    clock = clock or MonotonicClock()
    board = OpenCR(OpenCRConfig(port=args.opencr_port), clock=clock)
    lidar = LDS01(LDS01Config(port=args.lidar_port), clock=clock)
    try:
        fw = board.connect()
        print(
            f"OpenCR on {args.opencr_port}: model {fw.model_number:#06x}, model info {fw.model_information}"
            f" ({'Burger' if fw.model_information == 1 else 'not a Burger'}), firmware {fw.firmware_version}"
        )
        st = board.read_state()
        limits = TurtleBot3BackendConfig()
        verdict = (
            f"BELOW the {limits.battery_cutoff_v:.1f} V cut-off"
            if st.battery_v < limits.battery_cutoff_v
            else f"low (below {limits.battery_low_v:.1f} V): charge soon"
            if st.battery_v < limits.battery_low_v
            else "ok"
        )
        print(f"  battery {st.battery_v:.2f} V ({st.battery_pct:.0f} %) {verdict}, device status {st.device_status}")
        print(
            f"  IMU gyro {np.round(st.gyro_radps, 4).tolist()} rad/s, orientation wxyz "
            f"{np.round(st.orientation_wxyz, 4).tolist()} (yaw {st.yaw_rad:+.3f} rad)"
        )
        print(f"  wheel ticks {st.ticks.tolist()}, velocity {st.wheel_velocity_units.tolist()} x 0.229 rpm")
        lidar.start()
        seq = -1
        s = None
        for _ in range(int(args.scans)):
            s = lidar.wait_scan(seq, timeout_s=3.0)
            seq = s.seq
            r = s.ranges_m[s.valid]
            lo, hi = (float(r.min()), float(r.max())) if r.size else (float("nan"), float("nan"))
            print(
                f"LDS-01 revolution {s.seq}: {s.rpm:.1f} rpm, {int(s.valid.sum())}/360 returns, "
                f"range {lo:.3f}..{hi:.3f} m, mean {float(r.mean()) if r.size else float('nan'):.3f} m"
            )
        ls = lidar.stats
        print(
            f"  packets ok {ls.packets_ok}, rejected {ls.packets_rejected}, dropped {ls.packets_dropped}, "
            f"garbage bytes {ls.garbage_bytes}"
        )
        print(
            f"OpenCR comm: {board.stats.transactions} transactions, {board.stats.retries} retries, "
            f"{board.stats.data_glitches} out-of-range reads retried"
        )
        if st.battery_v < limits.battery_cutoff_v:
            print(f"check failed: battery {st.battery_v:.2f} V is below the {limits.battery_cutoff_v:.1f} V cut-off")
            return 1
        if s is not None and not lidar.config.rpm_ok(s.rpm):
            print(f"check failed: LDS-01 motor at {s.rpm:.1f} rpm, expected {lidar.config.nominal_rpm:.0f} rpm")
            return 1
        return 0
    except RealRobotError as e:
        print(f"check failed: {e}")
        return 1
    finally:
        lidar.close()
        board.close()

"""navgym.constants against the URDF (parsed with yourdfpy) and against each other."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yourdfpy

from navgym import constants as k
from navgym.sim.robot import urdf_path


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    with urdf_path() as p:
        return yourdfpy.URDF.load(str(p), load_meshes=False)


def _xyz(urdf: yourdfpy.URDF, frame: str) -> np.ndarray:
    return np.asarray(urdf.get_transform(frame, "base_footprint"))[:3, 3]


def test_wheel_constants_match_urdf(urdf: yourdfpy.URDF) -> None:
    (col,) = urdf.link_map["wheel_left_link"].collisions
    (vis,) = urdf.link_map["wheel_left_link"].visuals
    assert k.WHEEL_RADIUS_M == pytest.approx(col.geometry.sphere.radius)  # ground contact (see the URDF)
    assert k.WHEEL_RADIUS_M == pytest.approx(vis.geometry.cylinder.radius)
    assert k.WHEEL_WIDTH_M == pytest.approx(vis.geometry.cylinder.length)
    sep = _xyz(urdf, "wheel_left_link")[1] - _xyz(urdf, "wheel_right_link")[1]
    assert k.WHEEL_SEPARATION_M == pytest.approx(sep)
    assert k.HALF_TRACK_M == pytest.approx(sep / 2.0)


def test_frame_constants_match_urdf(urdf: yourdfpy.URDF) -> None:
    assert k.BASE_LINK_Z_M == pytest.approx(_xyz(urdf, "base_link")[2])
    scan = _xyz(urdf, "base_scan")
    assert k.SCAN_OFFSET_X_M == pytest.approx(scan[0])
    assert scan[1] == 0.0
    assert k.SCAN_HEIGHT_M == pytest.approx(scan[2])


def test_total_mass_matches_urdf(urdf: yourdfpy.URDF) -> None:
    # base_footprint and imu_link carry 1e-5 kg point masses for PyBullet only (see the URDF header)
    masses = {name: link.inertial.mass for name, link in urdf.link_map.items() if link.inertial is not None}
    assert masses.pop("base_footprint") == masses.pop("imu_link") == pytest.approx(1e-5)
    # TOTAL_MASS_KG is the fact sheet's 1.0017 kg, i.e. rounded to 0.1 g
    assert k.TOTAL_MASS_KG == pytest.approx(sum(masses.values()), abs=0.5e-4)


def test_derived_constants() -> None:
    assert k.TICK_TO_RAD == pytest.approx(2 * math.pi / k.TICKS_PER_REV)
    assert pytest.approx(0.2108, abs=1e-4) == k.FIRMWARE_MAX_LINEAR_MPS
    assert k.FIRMWARE_MAX_ANGULAR_RADPS == pytest.approx(k.FIRMWARE_MAX_LINEAR_MPS / k.HALF_TRACK_M)
    # the per-wheel XL430 limit binds before the firmware's linear clamp (0.2097 < 0.2108 m/s)
    assert k.MAX_WHEEL_RADPS * k.WHEEL_RADIUS_M < k.FIRMWARE_MAX_LINEAR_MPS
    assert k.SCAN_HEIGHT_M == pytest.approx(k.BASE_LINK_Z_M + 0.172)

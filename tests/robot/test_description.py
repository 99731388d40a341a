"""Robot descriptions: presets carry ROBOTIS's numbers; bad geometry is refused with the value named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym import constants as c
from navgym.robot.description import BURGER, WAFFLE, WAFFLE_PI, LidarGeometry, robot_preset


def test_burger_is_the_urdf_robot_and_its_lds01() -> None:
    assert (BURGER.wheel_radius_m, BURGER.half_track_m, BURGER.ticks_per_rev) == (0.033, 0.080, 4096)
    assert BURGER.lidar_x_m == c.SCAN_OFFSET_X_M and BURGER.lidar.beams == 360 and BURGER.lidar.full_circle
    np.testing.assert_allclose(BURGER.lidar.angles_rad[[0, 90, 359]], np.deg2rad([0.0, 90.0, 359.0]))
    assert BURGER.rad_per_tick == pytest.approx(c.TICK_TO_RAD)


def test_waffle_presets_are_wider_with_the_lidar_further_back() -> None:
    for d in (WAFFLE, WAFFLE_PI):
        assert d.wheel_separation_m == 0.287 and d.robot_radius_m == 0.220 and d.lidar_x_m == -0.064
    assert robot_preset("waffle_pi") is WAFFLE_PI
    with pytest.raises(ValueError, match=r"unknown robot 'wafle'; presets: \['burger', 'waffle', 'waffle_pi'\]"):
        robot_preset("wafle")


def test_a_240_degree_hokuyo_is_not_a_full_circle() -> None:
    g = LidarGeometry(683, math.radians(-120), math.radians(360 / 1024), 0.02, 5.6)
    assert not g.full_circle and math.degrees(g.fov_rad) == pytest.approx(239.77, abs=0.01)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"beams": 0}, "beams must be a positive int"),
        ({"angle_increment_rad": -0.1}, "angle_increment_rad"),
        ({"angle_increment_rad": 0.1}, r"beams \* increment <= 2 pi"),
        ({"range_min_m": 4.0}, "range_min_m < range_max_m"),
        ({"range_max_m": float("nan")}, "range_max_m must be a finite number"),
    ],
)
def test_bad_lidar_geometry_is_named(kw: dict[str, float], match: str) -> None:
    base = {"beams": 360, "angle_min_rad": 0.0, "angle_increment_rad": math.radians(1), "range_min_m": 0.12}
    base["range_max_m"] = 3.5
    with pytest.raises(ValueError, match=match):
        LidarGeometry(**{**base, **kw})  # type: ignore[arg-type]

"""Cluttered rooms: thin table legs a 360-beam scan can miss, boxes, few pillars."""

from __future__ import annotations

import math

import numpy as np

from navgym.constants import LANDMARK_RADIUS_M, LIDAR_BEAMS, LIDAR_MAX_RANGE_M
from navgym.scenarios import Episode
from navgym.scenarios.clutter import beam_gap_m
from navgym.scenarios.paths import shortest_path_m, world_costmap


def test_legs_are_2_to_3_cm_and_come_in_fours(episodes: dict[str, list[Episode]]) -> None:
    for ep in episodes["clutter"]:
        legs, pillars = ep.extras["legs"], ep.extras["pillars"]
        assert len(legs) >= 4 and len(legs) % 4 == 0
        assert np.all((2 * legs[:, 2] >= 0.02) & (2 * legs[:, 2] <= 0.03))
        assert len(pillars) <= 2 and np.all(pillars[:, 2] == LANDMARK_RADIUS_M)
        assert np.array_equal(ep.world.cylinders, np.vstack([legs, pillars]))
        assert len(ep.world.polygons) - 4 >= 3  # boxes besides the four walls


def test_a_leg_is_thinner_than_the_beam_spacing_at_range() -> None:
    assert beam_gap_m(LIDAR_MAX_RANGE_M) == LIDAR_MAX_RANGE_M * 2 * math.pi / LIDAR_BEAMS
    assert 2 * 0.015 < beam_gap_m(1.8)  # beyond ~1.7 m even the thickest leg fits between two beams


def test_the_first_scan_misses_some_legs(episodes: dict[str, list[Episode]]) -> None:
    """From the start, cast the 360 beams of an LDS-01 scan; a leg in range whose centre is not in any beam's
    first-hit set is missed. Over the episodes at least one leg in range is missed."""
    missed = 0
    for ep in episodes["clutter"]:
        x, y, th = ep.start
        beams = th + np.arange(LIDAR_BEAMS) * 2 * np.pi / LIDAR_BEAMS
        r = ep.world.ray_cast((x, y), beams, LIDAR_MAX_RANGE_M)
        hits = np.column_stack([x + r * np.cos(beams), y + r * np.sin(beams)])[np.isfinite(r)]
        for lx, ly, lr in ep.extras["legs"]:
            d = math.hypot(lx - x, ly - y)
            if d > LIDAR_MAX_RANGE_M:
                continue
            seen = np.any(np.hypot(hits[:, 0] - lx, hits[:, 1] - ly) <= lr + 1e-6)
            if not seen and ep.world.ray_cast((x, y), np.array([math.atan2(ly - y, lx - x)]), d)[0] >= d - lr - 1e-6:
                missed += 1  # in line of sight, in range, and no beam hit it
    assert missed >= 1


def test_start_and_goal_are_connected_with_the_robot_inflation(episodes: dict[str, list[Episode]]) -> None:
    for ep in episodes["clutter"]:
        length = shortest_path_m(world_costmap(ep.world), ep.start, ep.goal)
        assert 3.0 <= length <= 15.0 and length == ep.path_length_m

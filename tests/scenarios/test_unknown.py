"""The unknown family: no map given, and the goal is hidden from the first scan."""

from __future__ import annotations

import math

import numpy as np

from navgym.constants import LIDAR_BEAMS
from navgym.scenarios import Episode, get_scenario
from navgym.scenarios.suite import goal_hidden
from navgym.worlds import World


def test_the_map_is_not_given() -> None:
    assert get_scenario("unknown").map_given is False


def test_the_goal_is_not_visible_from_the_start(episodes: dict[str, list[Episode]]) -> None:
    for ep in episodes["unknown"]:
        x, y, _th = ep.start
        d = float(np.hypot(*(ep.goal - ep.start[:2])))
        hit = ep.world.ray_cast((x, y), np.array([math.atan2(ep.goal[1] - y, ep.goal[0] - x)]), d)
        assert hit[0] < d  # an obstacle lies on the segment start -> goal
        # the whole first scan, without range limit: no beam ends beyond the goal's disc in its direction
        beams = np.arange(LIDAR_BEAMS) * 2 * np.pi / LIDAR_BEAMS
        r = ep.world.ray_cast((x, y), beams, 100.0)
        ends = np.column_stack([x + r * np.cos(beams), y + r * np.sin(beams)])
        for (ex, ey), rr, b in zip(ends, r, beams, strict=True):
            # the goal disc (0.2 m) is crossed by beam b only if the beam reaches the goal's projection on it
            along = (ep.goal[0] - x) * math.cos(b) + (ep.goal[1] - y) * math.sin(b)
            off = abs(-(ep.goal[0] - x) * math.sin(b) + (ep.goal[1] - y) * math.cos(b))
            assert not (off <= 0.2 and 0 < along - math.sqrt(max(0.0, 0.04 - off * off)) <= rr), (ep.key, ex, ey)


def test_goal_hidden_sees_an_open_goal() -> None:
    box = np.array([[-0.5, -0.05], [0.5, -0.05], [0.5, 0.05], [-0.5, 0.05]])
    world = World("w", (box,), np.zeros((0, 3)), bounds=(-5.0, -5.0, 5.0, 5.0))
    assert goal_hidden(world, np.array([0.0, -1.0, 0.0]), np.array([0.0, 1.0]), 0.2)
    start = np.array([0.0, -1.0, 0.0])
    # centre ray crosses y = 0 at x = 0.45 (blocked), the disc's east point's at x = 0.55 (open): its edge shows
    assert world.ray_cast(start[:2], np.array([math.atan2(2.0, 0.9)]), 5.0)[0] < math.hypot(0.9, 2.0)
    assert not goal_hidden(world, start, np.array([0.9, 1.0]), 0.2)
    assert goal_hidden(world, start, np.array([0.9, 1.0]), 0.0)
    assert not goal_hidden(world, np.array([2.0, -1.0, 0.0]), np.array([2.0, 1.0]), 0.2)

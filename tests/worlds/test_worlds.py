"""Worlds as data: geometry queries against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.constants import ROBOT_RADIUS_M
from navgym.worlds import make_world, random_world, sample_start_goal, stage_world, turtlebot3_world


def test_turtlebot3_world_layout() -> None:
    w = turtlebot3_world()
    assert len(w.cylinders) == 9
    assert set(map(tuple, np.round(w.cylinders[:, :2], 6))) == {
        (x, y) for x in (-1.1, 0.0, 1.1) for y in (-1.1, 0.0, 1.1)
    }
    assert np.allclose(w.cylinders[:, 2], 0.15)
    assert w.is_free(w.default_start[:2], ROBOT_RADIUS_M)


def test_ray_cast_matches_hand_geometry() -> None:
    w = turtlebot3_world()
    # From (-2, -0.5) towards -x the inner wall edge (-2.933, 0)-(-1.4665, -2.540) is hit near x = -2.644.
    apo = 2.933 * np.sin(np.pi / 3)  # the hexagon built from its circumradius
    x_hit = -2.933 + 0.5 / apo * 1.4665
    r = w.ray_cast((-2.0, -0.5), np.array([np.pi]), 3.5)
    assert r[0] == pytest.approx(-2.0 - x_hit, abs=1e-9)
    # Straight at the pillar at the origin from (-0.55, 0): surface at distance 0.55 - 0.15.
    r = w.ray_cast((-0.55, 0.0), np.array([0.0]), 3.5)
    assert r[0] == pytest.approx(0.40, abs=1e-9)
    # Beyond max range -> inf.
    r = w.ray_cast((-2.0, -0.5), np.array([0.0]), 3.5)
    assert np.isinf(r[0])


def test_ray_cast_consistent_with_clearance() -> None:
    # A ray's hit point lies on an obstacle surface: its clearance is ~0.
    w = turtlebot3_world()
    ang = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    o = np.array([-2.0, -0.5])
    r = w.ray_cast(o, ang, 10.0)
    pts = o + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    assert np.all(np.isfinite(r))
    assert np.max(np.abs(w.clearance(pts))) < 1e-9


def test_raster_and_contains_agree() -> None:
    w = stage_world()
    occ, origin = w.raster(0.05)
    # the cylinder centre cell is occupied, the room centre is free
    rc = lambda x, y: (int((y - origin[1]) / 0.05), int((x - origin[0]) / 0.05))  # noqa: E731
    assert occ[rc(1.0, 1.0)] and not occ[rc(0.0, 0.0)]
    # occupied fraction close to the analytic area ratio of walls + cylinders
    h, t = 2.35, 0.15
    wall_area = (2 * (h + t)) ** 2 - (2 * h) ** 2
    cyl_area = 4 * np.pi * 0.15**2
    total = occ.size * 0.05**2
    assert occ.sum() * 0.05**2 == pytest.approx(wall_area + cyl_area, rel=0.08)
    assert total > wall_area


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_world_is_seeded_and_reachable(seed: int) -> None:
    a, b = random_world(seed), random_world(seed)
    assert np.array_equal(a.cylinders, b.cylinders)
    assert len(a.polygons) == len(b.polygons)
    rng = np.random.default_rng(seed)
    s, g = sample_start_goal(a, rng, min_distance_m=1.0)
    assert a.is_free(s[:2], ROBOT_RADIUS_M) and a.is_free(g, ROBOT_RADIUS_M)
    assert np.hypot(*(g - s[:2])) >= 1.0


def test_make_world_rejects_unknown_names() -> None:
    with pytest.raises(ValueError, match="unknown world"):
        make_world("moon_base")
    assert make_world("random-5").name == "random-5"


def test_sampled_episodes_stay_in_the_arena() -> None:
    # turtlebot3_world's bounding-box corners outside the hexagon are free space, but not part of the world:
    # from inside, a ray pointing away from the arena's centre always meets the outer wall; from a corner
    # outside it meets nothing
    import numpy as np

    from navgym.worlds import make_world, sample_start_goal

    world = make_world("turtlebot3_world")
    xmin, ymin, xmax, ymax = world.bounds
    centre = np.array([0.5 * (xmin + xmax), 0.5 * (ymin + ymax)])
    rng = np.random.default_rng(0)
    for _ in range(100):
        s, g = sample_start_goal(world, rng)
        for p in (s[:2], g):
            away = np.arctan2(*(p - centre)[::-1])
            assert np.isfinite(world.ray_cast(p, np.array([away]), 20.0)[0]), f"{p} is outside the arena"

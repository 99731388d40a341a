"""Worlds without pillars and the office floor as first-class cases: names, pairing with the pillared
worlds, reachability of every room, start/goal sampling, ground-truth rasters and both simulators."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from navgym.constants import ROBOT_RADIUS_M
from navgym.robot.backend import Twist
from navgym.sim.factory import make_backend
from navgym.worlds import free_space_mask, make_world, random_world, sample_start_goal, turtlebot3_world
from tests.envs.helpers import BACKENDS

NO_PILLAR_WORLDS = ["office", "turtlebot3_world-nopillars", "stage-nopillars", "random-3-p0", "random-11-p0"]

# one point inside each office room and in the corridor
OFFICE_ROOMS = [(-4.0, 2.5), (0.0, 2.5), (4.0, 1.5), (-3.5, -2.5), (1.0, -1.5), (4.5, -2.5), (0.0, 0.0)]


@pytest.mark.parametrize("name", NO_PILLAR_WORLDS)
def test_pillar_free_worlds_by_name(name: str) -> None:
    w = make_world(name)
    assert w.name == name and w.cylinders.shape == (0, 3)
    assert w.is_free(w.default_start[:2], ROBOT_RADIUS_M)


def test_nopillars_and_p0_keep_the_walls_and_start_of_their_pillared_world() -> None:
    tb3, bare = turtlebot3_world(), make_world("turtlebot3_world-nopillars")
    assert len(tb3.cylinders) == 9 and len(tb3.polygons) == len(bare.polygons)
    for a, b in zip(tb3.polygons, bare.polygons, strict=True):
        np.testing.assert_array_equal(a, b)
    assert bare.default_start == tb3.default_start and bare.bounds == tb3.bounds
    for seed in (3, 11):
        full = make_world(f"random-{seed}")
        assert len(full.cylinders) == 8
        for k in (0, 2, 8):
            w = make_world(f"random-{seed}-p{k}")
            assert w.name == f"random-{seed}-p{k}" and len(w.cylinders) == k
            np.testing.assert_array_equal(w.cylinders, full.cylinders[:k])  # the same pillars, fewer
            assert w.default_start == full.default_start
            for a, b in zip(full.polygons, w.polygons, strict=True):
                np.testing.assert_array_equal(a, b)
    many = make_world("random-4-p10")
    assert many.name == "random-4-p10" and len(many.cylinders) == 10


def test_random_world_keeps_the_name_it_was_asked_for() -> None:
    # seed 3 puts an interior wall on the start and is re-drawn internally
    assert random_world(3).name == "random-3" and make_world("random-3").name == "random-3"


@pytest.mark.parametrize("bad", ["office-nopillars", "random-x", "random-3-p", "random-3-q2", "random--1", "offic"])
def test_unknown_names_fail_closed(bad: str) -> None:
    with pytest.raises(ValueError, match="unknown world"):
        make_world(bad)


def test_office_is_a_connected_floor_of_rooms_and_doors() -> None:
    w = make_world("office")
    xmin, ymin, xmax, ymax = w.bounds
    assert xmax - xmin >= 10.0 and ymax - ymin >= 8.0
    free, origin = free_space_mask(w, 0.05, ROBOT_RADIUS_M + 0.1)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))

    def label(xy: tuple[float, float]) -> int:
        return int(labels[int((xy[1] - origin[1]) / 0.05), int((xy[0] - origin[0]) / 0.05)])

    start = label(w.default_start[:2])
    assert start > 0
    assert all(label(p) == start for p in OFFICE_ROOMS)  # every room reachable through its door
    # walls and corners: from the corridor the 360-beam scan sees walls on both sides and doorways
    ranges = w.ray_cast(w.default_start[:2], np.deg2rad(np.arange(360)), 3.5)
    assert np.isfinite(ranges).mean() > 0.5 and np.nanmin(ranges) < 1.0


@pytest.mark.parametrize("name", NO_PILLAR_WORLDS)
def test_start_goal_sampling_and_raster_work_without_pillars(name: str) -> None:
    w = make_world(name)
    rng = np.random.default_rng(0)
    free, origin = free_space_mask(w, 0.05, ROBOT_RADIUS_M + 0.1)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    for _ in range(20):
        s, g = sample_start_goal(w, rng, min_distance_m=1.0)
        assert np.hypot(*(g - s[:2])) >= 1.0
        rs = labels[int((s[1] - origin[1]) / 0.05), int((s[0] - origin[0]) / 0.05)]
        rg = labels[int((g[1] - origin[1]) / 0.05), int((g[0] - origin[0]) / 0.05)]
        assert rs == rg and rs > 0
    occ, org = w.raster(0.05)
    xs = org[0] + (np.arange(occ.shape[1]) + 0.5) * 0.05
    ys = org[1] + (np.arange(occ.shape[0]) + 0.5) * 0.05
    gx, gy = np.meshgrid(xs, ys)
    np.testing.assert_array_equal(occ, w.contains(np.stack([gx.ravel(), gy.ravel()], 1)).reshape(occ.shape))
    assert 0.02 < occ.mean() < 0.6


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["office", "turtlebot3_world-nopillars"])
def test_both_simulators_drive_the_pillar_free_worlds(backend: str, name: str) -> None:
    w = make_world(name)
    b = make_backend(backend, w)
    try:
        f = b.reset(seed=0)
        assert f.valid.sum() > 100 and len(b.sensing_truth.pillar_radii_m) == 0  # type: ignore[attr-defined]
        for _ in range(10):
            f = b.step(Twist(0.2, 0.0), 0.2)
        assert not f.collision and f.pose_true[0] > w.default_start[0] + 0.3
    finally:
        b.close()

"""The registry, seed ranges and determinism of the scenario suite."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.robot.sensing import SENSING_NAMES
from navgym.scenarios import (
    TEST_SEEDS,
    TRAIN_SEEDS,
    Episode,
    EpisodeSettings,
    Scenario,
    SeedRange,
    describe,
    get_scenario,
    list_scenarios,
)
from navgym.worlds import World
from navgym.worlds.catalog import check_reachable

FAMILIES = ("office", "clutter", "unknown", "tb3", "crowd")


def _same(a: Episode, b: Episode) -> bool:
    wa, wb = a.world, b.world
    return (
        wa.name == wb.name
        and len(wa.polygons) == len(wb.polygons)
        and all(np.array_equal(p, q) for p, q in zip(wa.polygons, wb.polygons, strict=True))
        and np.array_equal(wa.cylinders, wb.cylinders)
        and np.array_equal(a.start, b.start)
        and np.array_equal(a.goal, b.goal)
        and a.path_length_m == b.path_length_m
    )


def test_the_suite_lists_the_five_families() -> None:
    assert list_scenarios() == FAMILIES
    rows = describe()
    assert [r["name"] for r in rows] == list(FAMILIES)
    assert rows[2]["map_given"] is False and rows[0]["test_seeds"] == "[9000, 10000)"
    with pytest.raises(ValueError, match=r"unknown scenario 'kitchen'.*office"):
        get_scenario("kitchen")


@pytest.mark.parametrize("name", FAMILIES)
def test_held_out_and_training_seeds_are_fixed_and_disjoint(name: str) -> None:
    sc = get_scenario(name)
    assert (sc.test_seeds.start, sc.test_seeds.stop) == (9000, 10000)  # documented in navgym.scenarios.suite
    assert not sc.test_seeds.overlaps(sc.train_seeds)
    assert not set(range(sc.train_seeds.start, sc.train_seeds.stop)) & set(range(9000, 10000))
    assert sc.settings.sensing == "datasheet"
    assert sc.settings.map_given is (name != "unknown")


@pytest.mark.parametrize("name", FAMILIES)
def test_episodes_are_deterministic_and_seeded(name: str) -> None:
    sc = get_scenario(name)
    a = list(sc.episodes("test", 2))
    b = list(sc.episodes("test", 2))
    assert [e.seed for e in a] == [9000, 9001]
    assert all(_same(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0].start, a[1].start)  # another seed, another episode
    world, start, goal, seed = a[0]  # unpacks as (world, start, goal, seed)
    assert isinstance(world, World) and start.shape == (3,) and goal.shape == (2,) and seed == 9000
    assert a[0].key == f"{name}/v{sc.version}/9000" and sc.version == (2 if name == "clutter" else 1)
    train = next(sc.episodes("train", 1))
    assert train.seed == 0 and train.seed in TRAIN_SEEDS and train.seed not in TEST_SEEDS
    assert world.default_start == tuple(start)  # a runner that reads the world's start gets the episode's


def test_families_draw_independent_streams_for_one_seed() -> None:
    office, unknown = get_scenario("office").episode(9000), get_scenario("unknown").episode(9000)
    assert not np.array_equal(office.start, unknown.start)


def test_bad_requests_name_what_is_allowed() -> None:
    sc = get_scenario("tb3")
    with pytest.raises(ValueError, match=r"seed 9000 is not a train seed of 'tb3': allowed \[0, 9000\)"):
        sc.episode(9000, split="train")
    with pytest.raises(ValueError, match="split must be one of"):
        list(sc.episodes("val", 1))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="has 1000 test seeds"):
        list(sc.episodes("test", 1001))
    with pytest.raises(ValueError, match="n must be an integer >= 0"):
        list(sc.episodes("test", -1))
    with pytest.raises(ValueError, match="overlap"):
        Scenario("x", 1, "", EpisodeSettings(10), SeedRange(0, 100), SeedRange(50, 200), sc.generate)
    with pytest.raises(ValueError, match="stop > start"):
        SeedRange(5, 5)
    with pytest.raises(ValueError, match="sensing must be one of"):
        EpisodeSettings(10, sensing="perfect")
    with pytest.raises(ValueError, match="max_steps"):
        EpisodeSettings(0)
    assert "datasheet" in SENSING_NAMES


@pytest.mark.parametrize("name", ["tb3", "clutter", "crowd"])
def test_episodes_pass_the_envs_own_reachability_check(name: str) -> None:
    # NavEnv refuses a start/goal that check_reachable refuses: every episode must pass it
    for ep in get_scenario(name).episodes("test", 6):
        check_reachable(ep.world, ep.start, ep.goal, tolerance_m=ep.settings.goal_tolerance_m)
        if ep.world.name == "turtlebot3_world":  # inside the hexagonal wall (inner circumradius 2.933 m)
            assert np.hypot(*ep.start[:2]) < 2.933  # the bounding box corners outside the wall are farther
            assert np.hypot(*ep.goal) < 2.933


def test_tb3_keeps_the_continuity_worlds() -> None:
    sc = get_scenario("tb3")
    assert sc.episode(9000).world.name == "turtlebot3_world"
    assert sc.episode(9001).world.name == "random-9001"  # navgym compare's held-out rooms start at random-9000
    assert sc.episode(9001).world.cylinders.shape == (8, 3)
    assert sc.settings.max_steps == 600

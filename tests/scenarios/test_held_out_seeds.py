"""Every held-out seed builds; the two generator bugs stay fixed (tb3 seed 103, clutter seed 9004).

The full held-out range (5 families x 1000 seeds, ~20 min on one core) is ``slow``:
``pytest -m slow tests/scenarios/test_held_out_seeds.py``. The default run builds the first seeds of each
family (those the README's comparison runs) and the known bad ones."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.constants import ROBOT_RADIUS_M
from navgym.scenarios import get_scenario, list_scenarios
from navgym.scenarios.paths import world_costmap
from navgym.scenarios.sampling import sample_start_goal
from navgym.scenarios.suite import ARENA_SEARCH_M, arena_seed_xy
from navgym.sim.reset_options import start_pose
from navgym.worlds.catalog import make_world
from navgym.worlds.world import World

BLOCK = 100


def _check_builds(family: str, seeds: range) -> None:
    sc = get_scenario(family)
    bad: dict[int, str] = {}
    for s in seeds:
        try:
            ep = sc.episode(s, "test")
        except RuntimeError as e:
            bad[s] = str(e)
            continue
        clear = ep.world.clearance(np.vstack([ep.start[:2], ep.goal[:2]]))
        if np.any(clear < ROBOT_RADIUS_M):
            bad[s] = f"start/goal clearance {clear}"
    assert not bad, f"{family}: {len(bad)} held-out seeds do not build: {dict(list(bad.items())[:5])}"


@pytest.mark.parametrize("family", list_scenarios())
def test_the_first_held_out_seeds_of_every_family_build(family: str) -> None:
    r = get_scenario(family).test_seeds
    _check_builds(family, range(r.start, r.start + 10))


@pytest.mark.slow
@pytest.mark.parametrize("block", range(10))
@pytest.mark.parametrize("family", list_scenarios())
def test_every_held_out_seed_of_every_family_builds(family: str, block: int) -> None:
    r = get_scenario(family).test_seeds
    assert len(r) == 10 * BLOCK  # the blocks cover the range
    _check_builds(family, range(r.start + block * BLOCK, r.start + (block + 1) * BLOCK))


def test_tb3_seed_103_builds_from_the_free_cell_next_to_its_blocked_default_start() -> None:
    w = make_world("random-103")
    cm = world_costmap(w)
    rc = cm.world_to_cell(np.array(w.default_start[:2]))
    assert not cm.free[rc[0], rc[1]]  # the cause: 0.121 m from a wall, inflated over on the 5 cm raster
    seed_xy = arena_seed_xy(cm, w.default_start[:2])
    src = cm.world_to_cell(seed_xy)
    assert cm.free[src[0], src[1]] and np.hypot(*(seed_xy - np.array(w.default_start[:2]))) <= ARENA_SEARCH_M
    ep = get_scenario("tb3").episode(103, "train")
    assert ep.world.name == "random-103" and ep.path_length_m >= 1.0
    # a free default start is its own seed (the other episodes are unchanged)
    w0 = make_world("random-101")
    assert np.array_equal(arena_seed_xy(world_costmap(w0), w0.default_start[:2]), np.array(w0.default_start[:2]))


def test_arena_seed_fails_closed_far_from_free_space() -> None:
    box = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    cm = world_costmap(World("solid", (box,), np.zeros((0, 3)), bounds=(-1.2, -1.2, 1.2, 1.2)))
    with pytest.raises(ValueError, match="no free cell within"):
        arena_seed_xy(cm, (0.0, 0.0))


def test_clutter_seed_9004_is_accepted_by_the_env() -> None:
    sc = get_scenario("clutter")
    ep = sc.episode(9004, "test")
    assert sc.version == 2 and ep.key == "clutter/v2/9004" and ep.world.name == "clutter-v2-9004"
    start_pose(ep.world, tuple(ep.start))  # NavEnv's own check: raises below ROBOT_RADIUS_M of clearance
    assert ep.world.clearance(ep.goal[None, :2])[0] >= ROBOT_RADIUS_M


def test_the_sampler_rejects_starts_and_goals_its_raster_misses() -> None:
    """A costmap without the legs (as v1's raster was): every start and goal still keeps the robot's radius
    of exact clearance from the legs."""
    walls = (
        np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, -1.9], [-2.0, -1.9]]),
        np.array([[-2.0, 1.9], [2.0, 1.9], [2.0, 2.0], [-2.0, 2.0]]),
        np.array([[-2.0, -1.9], [-1.9, -1.9], [-1.9, 1.9], [-2.0, 1.9]]),
        np.array([[1.9, -1.9], [2.0, -1.9], [2.0, 1.9], [1.9, 1.9]]),
    )
    g = np.arange(-1.5, 1.51, 0.4)
    legs = np.array([(x, y, 0.012) for x in g for y in g])
    bounds = (-2.0, -2.0, 2.0, 2.0)
    world = World("legs", walls, legs, bounds=bounds)
    blind = world_costmap(World("no-legs", walls, np.zeros((0, 3)), bounds=bounds))
    drawn = 0
    for seed in range(30):
        s = sample_start_goal(world, np.random.default_rng(seed), (0.5, 10.0), costmap=blind)
        if s is None:
            continue
        drawn += 1
        assert world.clearance(np.vstack([s.start[:2], s.goal[:2]])).min() >= ROBOT_RADIUS_M, seed
    assert drawn >= 20

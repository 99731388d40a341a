"""The scenario suite (issue 15): named, versioned, seeded families of worlds, start/goal pairs and episode
settings, with fixed held-out seed ranges. Pure numpy/scipy: worlds are :class:`navgym.worlds.World` data.

>>> from navgym.scenarios import get_scenario
>>> for world, start, goal, seed in get_scenario("office").episodes("test", 2): ...
"""

from navgym.scenarios.base import Episode, EpisodeSettings, Scenario, SeedRange
from navgym.scenarios.crowd import Pedestrian, positions_at, world_at
from navgym.scenarios.suite import SCENARIOS, TEST_SEEDS, TRAIN_SEEDS, describe, get_scenario, list_scenarios

__all__ = [
    "SCENARIOS",
    "TEST_SEEDS",
    "TRAIN_SEEDS",
    "Episode",
    "EpisodeSettings",
    "Pedestrian",
    "Scenario",
    "SeedRange",
    "describe",
    "get_scenario",
    "list_scenarios",
    "positions_at",
    "world_at",
]

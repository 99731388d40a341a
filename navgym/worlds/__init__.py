"""World definitions as pure data (no pybullet)."""

from navgym.worlds.catalog import (
    WORLD_NAMES,
    check_reachable,
    free_space_mask,
    make_world,
    random_world,
    sample_start_goal,
    stage_world,
    turtlebot3_world,
)
from navgym.worlds.world import World

__all__ = [
    "WORLD_NAMES",
    "World",
    "check_reachable",
    "free_space_mask",
    "make_world",
    "random_world",
    "sample_start_goal",
    "stage_world",
    "turtlebot3_world",
]

"""The scenario data types: seed ranges, episode settings, one episode, and a named, versioned family.

A :class:`Scenario` maps an integer seed to an :class:`Episode` (world + start + goal + settings) through a
pure generator, so the same (scenario, version, seed) is the same episode on every machine. Each family
fixes a held-out ``test`` seed range and a disjoint ``train`` range; :meth:`Scenario.episodes` walks them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from navgym.robot.sensing import SENSING_NAMES
from navgym.slam.grid import OccupancyGrid
from navgym.worlds.given_map import given_map
from navgym.worlds.world import FloatArray, World

Split = Literal["train", "test"]
SPLITS: tuple[Split, ...] = ("train", "test")


@dataclass(frozen=True, slots=True)
class SeedRange:
    """The half-open integer range [start, stop) of episode seeds."""

    start: int
    stop: int

    def __post_init__(self) -> None:
        for name in ("start", "stop"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"SeedRange.{name} must be an integer >= 0, got {v!r}")
        if self.stop <= self.start:
            raise ValueError(f"SeedRange needs stop > start, got [{self.start}, {self.stop})")

    def __len__(self) -> int:
        return self.stop - self.start

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int | np.integer) and self.start <= int(seed) < self.stop

    def overlaps(self, other: SeedRange) -> bool:
        return self.start < other.stop and other.start < self.stop


@dataclass(frozen=True, slots=True)
class EpisodeSettings:
    """How an episode of a family runs: step budget (NavEnv steps, 5 Hz control: 600 steps = 120 s),
    the simulated sensing profile, and whether the agent may be given the world's map in advance."""

    max_steps: int
    sensing: str = "datasheet"
    map_given: bool = True
    goal_tolerance_m: float = 0.2

    def __post_init__(self) -> None:
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        if self.sensing not in SENSING_NAMES:
            raise ValueError(f"sensing must be one of {SENSING_NAMES}, got {self.sensing!r}")
        if not isinstance(self.map_given, bool):
            raise ValueError(f"map_given must be a bool, got {self.map_given!r}")
        if not (math.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0):
            raise ValueError(f"goal_tolerance_m must be finite and > 0, got {self.goal_tolerance_m!r}")


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode of a scenario. Iterating yields ``(world, start, goal, seed)``, so
    ``for world, start, goal, seed in scenario.episodes("test", 10)`` works; the other fields ride along.

    ``start`` is (x, y, theta) [m, rad], ``goal`` (x, y) [m]; ``path_length_m`` is the shortest collision-free
    length with the robot's inflation (:func:`navgym.scenarios.paths.shortest_path_m`); ``extras`` holds
    family data (the crowd's pedestrians, the office's rooms and doors)."""

    scenario: str
    version: int
    seed: int
    world: World
    start: FloatArray
    goal: FloatArray
    path_length_m: float
    settings: EpisodeSettings
    extras: dict[str, Any] = field(default_factory=dict)

    def __iter__(self) -> Iterator[Any]:
        return iter((self.world, self.start, self.goal, self.seed))

    @property
    def key(self) -> str:
        """``<scenario>/v<version>/<seed>``: names the episode in tables and paired tests."""
        return f"{self.scenario}/v{self.version}/{self.seed}"

    def given_map(self) -> OccupancyGrid | None:
        """The map the task hands an agent in advance: the world's static occupancy grid
        (:func:`navgym.worlds.given_map.given_map`) when ``settings.map_given``, else None (``unknown``)."""
        return given_map(self.world) if self.settings.map_given else None


EpisodeGenerator = Callable[[int], Episode]


@dataclass(frozen=True)
class Scenario:
    """A named, versioned family: ``generate(seed)`` builds the episode of ``seed`` (pure, deterministic).

    Bump ``version`` whenever a change to the generator changes any episode, so stored results name the
    episodes they were run on."""

    name: str
    version: int
    description: str
    settings: EpisodeSettings
    test_seeds: SeedRange
    train_seeds: SeedRange
    generate: EpisodeGenerator = field(repr=False)

    def __post_init__(self) -> None:
        if self.test_seeds.overlaps(self.train_seeds):
            raise ValueError(
                f"scenario {self.name!r}: train seeds [{self.train_seeds.start}, {self.train_seeds.stop}) overlap "
                f"the held-out test seeds [{self.test_seeds.start}, {self.test_seeds.stop})"
            )

    @property
    def map_given(self) -> bool:
        return self.settings.map_given

    def seeds(self, split: Split) -> SeedRange:
        if split == "test":
            return self.test_seeds
        if split == "train":
            return self.train_seeds
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")

    def episode(self, seed: int, split: Split | None = None) -> Episode:
        """The episode of ``seed``; with ``split``, ValueError unless the seed lies in that split's range."""
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        if split is not None and seed not in self.seeds(split):
            r = self.seeds(split)
            raise ValueError(f"seed {seed} is not a {split} seed of {self.name!r}: allowed [{r.start}, {r.stop})")
        return self.generate(int(seed))

    def episodes(self, split: Split = "test", n: int = 10, first: int = 0) -> Iterator[Episode]:
        """The ``n`` episodes of seeds ``start + first`` .. ``start + first + n - 1`` of the split's range."""
        r = self.seeds(split)
        for name, v in (("n", n), ("first", first)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if first + n > len(r):
            raise ValueError(
                f"{self.name!r} has {len(r)} {split} seeds [{r.start}, {r.stop}); asked for first={first}, n={n}"
            )
        for s in range(r.start + first, r.start + first + n):
            yield self.generate(s)


def episode_rng(family: str, seed: int, attempt: int = 0) -> np.random.Generator:
    """The random stream of one generation attempt: seeded by (family id, seed, attempt), so families with
    the same seed draw independent worlds and a retry after a rejected draw is itself deterministic."""
    fam = int.from_bytes(family.encode("utf-8")[:8].ljust(8, b"\0"), "little")
    return np.random.default_rng([fam, int(seed), int(attempt)])

"""The world sizes ``navgym scenarios`` lists hold for the worlds the generators draw."""

from __future__ import annotations

import pytest

from navgym.scenarios import describe, get_scenario, list_scenarios
from navgym.scenarios.suite import WORLD_SIZE_M

WALLS_M = 2 * 0.15  # the outer walls' thickness on both sides, which the listed interior size excludes


@pytest.mark.parametrize("name", list_scenarios())
def test_every_generated_world_fits_the_listed_size(name: str) -> None:
    (w0, w1), (h0, h1) = WORLD_SIZE_M[name]
    sc = get_scenario(name)
    seeds = [*range(sc.test_seeds.start, sc.test_seeds.start + 3), sc.train_seeds.start, sc.train_seeds.start + 1]
    for seed in seeds:
        xmin, ymin, xmax, ymax = sc.episode(seed).world.bounds
        w, h = xmax - xmin - WALLS_M, ymax - ymin - WALLS_M
        assert w0 - 1e-6 <= w <= w1 + 1e-6 and h0 - 1e-6 <= h <= h1 + 1e-6, (name, seed, w, h)


def test_the_listing_carries_size_and_goal_radius() -> None:
    rows = {r["name"]: r for r in describe()}
    assert set(rows) == set(WORLD_SIZE_M)
    assert rows["crowd"]["world_size"] == "8-12 x 6-9 m" and rows["tb3"]["goal_tolerance_m"] == 0.2

"""The packed, vectorised walker model (PedestrianTable) against a per-walker oracle: np.interp of each
coordinate over the loop's cumulative arc length."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.scenarios import get_scenario
from navgym.scenarios.crowd import Pedestrian, positions_at, trajectories
from navgym.worlds.pedestrians import PedestrianTable


def _oracle(p: Pedestrian, t: np.ndarray) -> np.ndarray:
    loop = np.vstack([p.waypoints, p.waypoints[:1]])  # closed: back to the first waypoint
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(loop, axis=0), axis=1))])
    s = np.mod(p.phase_m + p.speed_mps * t, cum[-1])
    return np.stack([np.interp(s, cum, loop[:, 0]), np.interp(s, cum, loop[:, 1])], axis=1)


def test_table_matches_the_oracle_for_loops_of_different_lengths() -> None:
    rng = np.random.default_rng(3)
    peds = [
        Pedestrian(rng.uniform(-5, 5, size=(k, 2)), float(rng.uniform(0.3, 1.2)), 0.25, float(rng.uniform(-3, 30)))
        for k in (2, 3, 5, 7, 4)
    ]
    t = np.concatenate([np.linspace(0.0, 200.0, 997), [0.0, 1e-9, 1e4]])
    got = PedestrianTable.of(peds).at_times(t)  # (T, P, 2)
    for i, p in enumerate(peds):
        np.testing.assert_allclose(got[:, i], _oracle(p, t), atol=1e-9)
    np.testing.assert_allclose(trajectories(peds, t)[2], _oracle(peds[2], t), atol=1e-9)
    np.testing.assert_allclose(positions_at(peds, 17.3), [_oracle(p, np.array([17.3]))[0] for p in peds], atol=1e-9)


def test_table_of_the_crowd_episodes_and_of_nobody() -> None:
    ep = get_scenario("crowd").episode(9000)
    peds = ep.extras["pedestrians"]
    table = PedestrianTable.of(peds)
    assert len(table) == len(peds) and np.all(table.radii_m == 0.25)
    np.testing.assert_allclose(table.cylinders_at(5.0)[:, :2], [_oracle(p, np.array([5.0]))[0] for p in peds])
    empty = PedestrianTable.of(())
    assert empty.at(3.0).shape == (0, 2) and empty.at_times(np.arange(4.0)).shape == (4, 0, 2)
    with pytest.raises(ValueError, match="t_s must be finite"):
        table.at(float("nan"))
    with pytest.raises(ValueError, match=r"pedestrians\[0\]"):
        PedestrianTable.of([np.zeros((2, 2))])  # type: ignore[list-item]

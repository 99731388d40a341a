"""The agent comparison harness: seeded suites, identical results wherever an episode runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.eval.compare import (
    make_suite,
    markdown_table,
    run_spec,
    run_suite,
    summarize,
    write_outputs,
)
from navgym.eval.episode import EpisodeRecord


def test_suite_is_seeded_and_holds_out_random_worlds() -> None:
    a, b = make_suite(100, seed=1), make_suite(100, seed=1)
    assert a == b and len(a) == 100
    held = [s for s in a if s.world.startswith("random-")]
    assert len(held) == 50
    assert all(int(s.world.split("-")[1]) >= 9000 for s in held)  # never the training world
    assert len({s.seed for s in a}) == 100
    with pytest.raises(ValueError, match="n_episodes"):
        make_suite(0)


def _fake(agent: str, i: int, success: bool, spl: float) -> EpisodeRecord:
    return EpisodeRecord(
        episode=i,
        seed=i,
        agent=agent,
        start_xy=(0.0, 0.0),
        goal_xy=(2.5, 0.0),
        success=success,
        collision=not success,
        timeout=False,
        steps=100,
        time_s=20.0,
        path_length_m=3.0,
        shortest_m=2.5,
        spl=spl,
        final_distance_m=0.1,
        pose_rmse_m=0.02,
        world="w",
        sct=spl,
        min_clearance_m=0.1,
    )


def test_summary_means_and_confidence_intervals() -> None:
    res = [_fake("a", i, i % 2 == 0, 0.8 if i % 2 == 0 else 0.0) for i in range(10)]
    (row,) = summarize(res)
    m, lo, hi = row["success"]
    assert m == pytest.approx(0.5)
    # Wilson score interval for 5 of 10 at 95 %: centre 0.5, half width z sqrt(pq/n + z^2/4n^2) / (1 + z^2/n)
    z = 1.959963984540054
    half = z * math.sqrt(0.25 / 10 + z * z / 400) / (1 + z * z / 10)
    assert (lo, hi) == pytest.approx((0.5 - half, 0.5 + half), rel=1e-9)
    # all successes: the interval still has width (mean +- t would claim certainty)
    (all_ok,) = summarize([_fake("b", i, True, 0.9) for i in range(10)])
    assert all_ok["success"][0] == 1.0 and all_ok["success"][1] < 0.75
    assert all_ok["success"][2] == pytest.approx(1.0)
    # continuous metrics: Student-t 95 % interval, t(0.975, 9) * s / sqrt(10)
    spl_m, spl_lo, spl_hi = row["spl"]
    s = np.std([0.8, 0.0] * 5, ddof=1)
    assert spl_m == pytest.approx(0.4)
    assert (spl_hi - spl_lo) / 2 == pytest.approx(2.2621571627 * s / math.sqrt(10), rel=1e-6)
    assert "| a | 10 |" in markdown_table([row])


def test_one_episode_is_deterministic_and_scored() -> None:
    spec = make_suite(1, seed=0)[0]
    r1 = run_spec(spec, "astar", backend="kinematic", max_steps=400)
    r2 = run_spec(spec, "astar", backend="kinematic", max_steps=400)
    assert r1 == r2
    assert r1.success and not r1.collision
    assert 0.0 < r1.spl <= 1.0
    assert r1.spl == pytest.approx(r1.shortest_m / max(r1.shortest_m, r1.path_length_m))
    assert r1.min_clearance_m > 0.0


def test_pool_and_serial_give_the_same_table(tmp_path) -> None:
    specs = make_suite(4, seed=2)
    serial = run_suite(specs, ["astar"], workers=1, progress=False)
    pooled = run_suite(specs, ["astar"], workers=2, progress=False)
    assert serial == pooled
    out = write_outputs(pooled, tmp_path)
    assert out["csv"].read_text().count("\n") == 5 and out["png"].stat().st_size > 0


def test_local_ray_gives_the_same_table_as_the_pool() -> None:
    pytest.importorskip("ray")
    specs = make_suite(2, seed=3)
    pooled = run_suite(specs, ["astar"], workers=2, progress=False)
    rayed = run_suite(specs, ["astar"], ray_address="local", progress=False)
    assert markdown_table(summarize(pooled)) == markdown_table(summarize(rayed))
    assert pooled == rayed


def test_unknown_backend_raises_before_any_env_is_built(monkeypatch: pytest.MonkeyPatch) -> None:
    import gymnasium as gym

    def no_make(*args: object, **kwargs: object) -> None:
        raise AssertionError("gym.make must not be reached with an unknown backend")

    monkeypatch.setattr(gym, "make", no_make)
    spec = make_suite(1, seed=0)[0]
    with pytest.raises(ValueError, match=r"unknown backend 'mujoco'; choose one of \['kinematic', 'pybullet'\]"):
        run_spec(spec, "astar", backend="mujoco")
    with pytest.raises(ValueError, match="unknown backend 'mujoco'"):
        run_suite([spec], ["astar"], backend="mujoco", workers=1, progress=False)


@pytest.mark.parametrize(("n_specs", "agents"), [(0, ["astar"]), (1, []), (0, [])])
def test_run_suite_needs_specs_and_agents(n_specs: int, agents: list[str]) -> None:
    specs = make_suite(1, seed=0)[:n_specs]
    with pytest.raises(
        ValueError, match=f"need at least one episode spec and one agent, got {n_specs} and {len(agents)}"
    ):
        run_suite(specs, agents, workers=1, progress=False)

"""The agent comparison harness: seeded suites, identical results wherever an episode runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.eval.compare import (
    EpisodeResult,
    make_suite,
    markdown_table,
    run_episode,
    run_suite,
    summarize,
    write_outputs,
)


def test_suite_is_seeded_and_holds_out_random_worlds() -> None:
    a, b = make_suite(100, seed=1), make_suite(100, seed=1)
    assert a == b and len(a) == 100
    held = [s for s in a if s.world.startswith("random-")]
    assert len(held) == 50
    assert all(int(s.world.split("-")[1]) >= 9000 for s in held)  # never the training world
    assert len({s.seed for s in a}) == 100
    with pytest.raises(ValueError, match="n_episodes"):
        make_suite(0)


def _fake(agent: str, i: int, success: bool, spl: float) -> EpisodeResult:
    return EpisodeResult(agent, i, "w", i, success, not success, False, 3.0, 2.5, 20.0, spl, spl, 0.1, 0.02, 100)


def test_summary_means_and_confidence_intervals() -> None:
    res = [_fake("a", i, i % 2 == 0, 0.8 if i % 2 == 0 else 0.0) for i in range(10)]
    (row,) = summarize(res)
    m, h = row["success"]
    assert m == pytest.approx(0.5)
    # Student-t 95 % half width for 10 Bernoulli(0.5) samples: t(0.975, 9) * s / sqrt(10)
    s = np.std([1, 0] * 5, ddof=1)
    assert h == pytest.approx(2.2621571627 * s / math.sqrt(10), rel=1e-6)
    assert row["spl"][0] == pytest.approx(0.4)
    assert "| a | 10 |" in markdown_table([row])


def test_one_episode_is_deterministic_and_scored() -> None:
    spec = make_suite(1, seed=0)[0]
    r1 = run_episode(spec, "astar", backend="kinematic", max_steps=400)
    r2 = run_episode(spec, "astar", backend="kinematic", max_steps=400)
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

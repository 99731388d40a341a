"""``navgym compare --suite``: held-out specs per family, the same episodes for every agent, paired tests
that mark a difference only when it is significant, and the outputs they are written to."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest
from scipy import stats

from navgym.eval import suite_compare
from navgym.eval.episode import EpisodeRecord
from navgym.eval.suite_compare import (
    ALPHA,
    RefusedEpisode,
    SuiteEpisodeSpec,
    family_of,
    family_results,
    run_suite_episodes,
    run_suite_spec,
    split_refused,
    suite_specs,
)
from navgym.eval.suite_report import family_table, run_suite_compare, write_suite_outputs
from navgym.scenarios import get_scenario, list_scenarios


def test_specs_are_the_first_held_out_seeds_of_each_family() -> None:
    specs = suite_specs(["office", "tb3"], 3)
    assert [(s.family, s.seed) for s in specs] == [(f, 9000 + i) for f in ("office", "tb3") for i in range(3)]
    assert [s.episode_id for s in specs] == list(range(6))
    assert all(s.seed in get_scenario(s.family).test_seeds for s in specs)
    assert [s.seed for s in suite_specs(["crowd"], 2, first=5)] == [9005, 9006]
    assert {s.family for s in suite_specs(None, 1)} == set(list_scenarios())
    with pytest.raises(ValueError, match=r"unknown scenario 'kitchen'.*office"):
        suite_specs(["office", "kitchen"], 1)
    with pytest.raises(ValueError, match="twice"):
        suite_specs(["tb3", "tb3"], 1)
    with pytest.raises(ValueError, match="per_family >= 1"):
        suite_specs(["tb3"], 0)
    with pytest.raises(ValueError, match=r"1000 held-out seeds \[9000, 10000\)"):
        suite_specs(["tb3"], 2, first=999)


def _rec(agent: str, family: str, seed: int, success: bool, spl: float, goal: float = 2.0) -> EpisodeRecord:
    return EpisodeRecord(
        episode=seed,
        seed=seed,
        agent=agent,
        start_xy=(0.0, 0.0),
        goal_xy=(goal, 0.0),
        success=success,
        collision=not success,
        timeout=False,
        steps=50,
        time_s=10.0,
        path_length_m=2.2,
        shortest_m=2.0,
        spl=spl,
        final_distance_m=0.1,
        pose_rmse_m=0.05,
        world=f"{family}/v1/{seed}",
        sct=spl / 2,
        min_clearance_m=0.1,
    )


def _agents(n: int, lose: dict[str, int], family: str = "office") -> list[EpisodeRecord]:
    """The reference solves all n episodes (SPL 0.9); agent a fails its first lose[a] episodes (SPL 0 there)."""
    recs = [_rec("astar", family, s, True, 0.9) for s in range(n)]
    for a, k in lose.items():
        recs += [_rec(a, family, s, s >= k, 0.9 if s >= k else 0.0) for s in range(n)]
    return recs


def test_a_difference_is_marked_only_when_mcnemar_or_the_bootstrap_says_so() -> None:
    # one-sided discordance: exact McNemar p = 2 * 0.5**k; 6 episodes -> 0.031 (< 5 %), 5 -> 0.0625 (not)
    recs = _agents(20, {"six": 6, "five": 5, "same": 0})
    (fr,) = family_results(recs, "astar", n_resamples=2000)
    assert fr.family == "office" and set(fr.pairs) == {"six", "five", "same"}
    p6, p5 = fr.pairs["six"].mcnemar.p_value, fr.pairs["five"].mcnemar.p_value
    assert p6 == pytest.approx(stats.binomtest(0, 6, 0.5).pvalue) == pytest.approx(2 / 64)
    assert p5 == pytest.approx(2 / 32) and p5 > ALPHA > p6
    assert fr.success_significant("six") and not fr.success_significant("five")
    assert not fr.success_significant("same") and not fr.spl_significant("same")
    assert not fr.success_significant("astar")  # the reference is not tested against itself
    # SPL(a) - SPL(ref): mean -0.9 k / n; the paired bootstrap interval excludes 0 for both losing agents
    assert fr.pairs["six"].spl.mean_diff == pytest.approx(-0.9 * 6 / 20)
    assert fr.spl_significant("six") and fr.spl_significant("five")
    table = family_table(fr)
    rows = {line.split("|")[1].strip(): line for line in table.splitlines()[2:]}
    assert rows["astar"].count("(reference)") == 2
    # the success column is marked for "six" only; both SPL columns are marked
    succ_cell = {a: rows[a].split("|")[-3] for a in ("six", "five", "same")}
    spl_cell = {a: rows[a].split("|")[-2] for a in ("six", "five", "same")}
    assert succ_cell["six"].strip().endswith("*") and "p=0.031" in succ_cell["six"] and "0/6" in succ_cell["six"]
    assert not succ_cell["five"].strip().endswith("*") and not succ_cell["same"].strip().endswith("*")
    assert spl_cell["six"].strip().endswith("*") and spl_cell["five"].strip().endswith("*")
    assert not spl_cell["same"].strip().endswith("*")
    assert "-0.30 (p=" in succ_cell["six"]  # 14/20 - 20/20, the sign is agent minus reference


def test_a_small_spl_difference_with_equal_success_is_not_marked() -> None:
    rng = np.random.default_rng(3)
    recs = [_rec("astar", "tb3", s, True, float(v)) for s, v in enumerate(rng.uniform(0.6, 1.0, 30))]
    noise = rng.normal(0.0, 0.1, 30)
    recs += [
        _rec("rrt", "tb3", r.seed, True, float(np.clip(r.spl + e, 0, 1))) for r, e in zip(recs, noise, strict=True)
    ]
    (fr,) = family_results(recs, "astar", n_resamples=2000)
    b = fr.pairs["rrt"].spl
    assert b.low < 0 < b.high and not fr.spl_significant("rrt") and not fr.success_significant("rrt")
    # shift every rrt episode by -0.2: now the interval excludes 0
    shifted = [dataclasses.replace(r, spl=r.spl - 0.2) if r.agent == "rrt" else r for r in recs]
    (fr2,) = family_results(shifted, "astar", n_resamples=2000)
    assert fr2.pairs["rrt"].spl.high < 0 and fr2.spl_significant("rrt")


def test_families_are_tested_separately_and_agents_must_share_episodes() -> None:
    recs = _agents(10, {"rrt": 8}, "office") + _agents(10, {"rrt": 0}, "tb3")
    office, tb3 = family_results(recs, "astar", n_resamples=500)
    assert (office.family, tb3.family) == ("office", "tb3")
    assert office.success_significant("rrt") and not tb3.success_significant("rrt")
    assert [r["episodes"] for r in office.rows] == [10, 10]
    with pytest.raises(ValueError, match="reference agent 'dijkstra'"):
        family_results(recs, "dijkstra")
    missing = [r for r in recs if not (r.agent == "rrt" and r.world == "office/v1/3")]
    with pytest.raises(ValueError, match="ran different episodes"):
        family_results(missing, "astar")
    moved = [dataclasses.replace(r, goal_xy=(9.0, 0.0)) if r.agent == "rrt" and r.seed == 2 else r for r in recs]
    with pytest.raises(ValueError, match="office episode office/v1/2"):
        family_results(moved, "astar")
    with pytest.raises(ValueError, match="not a suite episode key"):
        family_of(dataclasses.replace(recs[0], world="turtlebot3_world"))


def test_outputs_csv_json_and_one_png_per_family(tmp_path) -> None:
    recs = _agents(8, {"rrt": 6}, "office") + _agents(8, {"rrt": 1}, "crowd")
    recs = [dataclasses.replace(r, pose_rmse_m=math.nan) if r.seed == 0 else r for r in recs]  # NaN -> JSON null
    results = family_results(recs, "astar", n_resamples=500)
    paths = write_suite_outputs(recs, tmp_path, results, header="H\n\n", meta={"agents": ["astar", "rrt"]})
    with open(paths["csv"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(recs) and {r["family"] for r in rows} == {"office", "crowd"}
    doc = json.loads(paths["json"].read_text())  # strict JSON: would fail on NaN
    fams = {f["family"]: f for f in doc["families"]}
    assert doc["alpha"] == ALPHA and doc["agents"] == ["astar", "rrt"]
    (pair,) = fams["office"]["pairs"]
    assert pair["a"] == "rrt" and pair["b"] == "astar" and pair["success_significant"] is True
    assert fams["crowd"]["pairs"][0]["success_significant"] is False
    md = paths["md"].read_text()
    assert md.startswith("H\n") and "### office" in md and "### crowd" in md and "Yokoyama" in md
    for fam in ("office", "crowd"):
        png = paths[f"png_{fam}"]
        assert png.name == f"suite_{fam}.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_agent_runs_the_scenario_episode_itself() -> None:
    """Real episodes (3 steps): each agent starts at the episode's start and drives to its goal."""
    specs = [SuiteEpisodeSpec(0, "tb3", 9001, max_steps=3), SuiteEpisodeSpec(1, "clutter", 9000, max_steps=3)]
    recs, refused = run_suite_episodes(specs, ["astar", "gt-astar"], workers=1, progress=False)
    assert refused == []
    assert [(r.agent, r.world) for r in recs] == [
        (a, w) for a in ("astar", "gt-astar") for w in ("tb3/v1/9001", "clutter/v2/9000")
    ]
    for r in recs:
        ep = get_scenario(family_of(r)).episode(r.seed)
        assert r.steps == 3 and r.timeout
        assert np.allclose(r.start_xy, ep.start[:2]) and np.allclose(r.goal_xy, ep.goal[:2])
    assert len(family_results(recs, "astar", n_resamples=200)) == 2


def test_crowd_episodes_hand_their_pedestrians_to_the_env(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, object] = {}

    def fake_run_episode(env: object, agent: object, **kw: object) -> EpisodeRecord:
        seen.update(kw)
        return _rec("astar", "x", 0, True, 1.0)

    monkeypatch.setattr(suite_compare, "run_episode", fake_run_episode)
    ep = get_scenario("crowd").episode(9003)
    rec = run_suite_spec(SuiteEpisodeSpec(0, "crowd", 9003), "astar")
    opts = seen["options"]
    assert isinstance(opts, dict) and rec.world == "crowd/v1/9003"
    assert len(opts["pedestrians"]) == len(ep.extras["pedestrians"]) >= 4
    assert all(
        np.array_equal(a.waypoints, b.waypoints)
        for a, b in zip(opts["pedestrians"], ep.extras["pedestrians"], strict=True)
    )
    assert opts["start"] == tuple(ep.start) and seen["seed"] == 9003
    run_suite_spec(SuiteEpisodeSpec(0, "tb3", 9000), "astar")
    assert "pedestrians" not in seen["options"]  # type: ignore[operator]


def test_run_suite_compare_checks_before_running(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_run(*a: object, **k: object) -> None:
        raise AssertionError("a bad argument must fail before any episode runs")

    monkeypatch.setattr("navgym.eval.suite_report.run_suite_episodes", no_run)
    out = tmp_path / "o"
    for kw, msg in (
        ({"agents": ["astar", "astar"]}, "twice"),
        ({"agents": ["rrt"]}, "reference agent 'astar' is not among"),
        ({"agents": ["astar"], "families": ["kitchen"]}, "unknown scenario"),
        ({"agents": ["astar"], "per_family": 0}, "per_family"),
        ({"agents": ["astar"], "backend": "gazebo"}, "unknown backend"),
        ({"agents": ["astar"], "workers": 0}, "workers"),
    ):
        args = {"agents": ["astar"]} | kw
        with pytest.raises(ValueError, match=msg):
            run_suite_compare(out, args.pop("agents"), **args)  # type: ignore[arg-type]


def test_an_episode_the_env_refuses_is_left_out_for_every_agent(monkeypatch: pytest.MonkeyPatch) -> None:
    good = get_scenario("tb3").episode(9000)
    x, y, _r = good.world.cylinders[0]
    bad = dataclasses.replace(good, start=np.array([x, y, 0.0]))  # on a pillar: NavEnv refuses the start

    class _Family:
        def episode(self, seed: int, split: str | None = None) -> object:
            return bad

    monkeypatch.setattr(suite_compare, "get_scenario", lambda name: _Family())
    out = run_suite_spec(SuiteEpisodeSpec(4, "tb3", 9000), "astar")
    assert isinstance(out, RefusedEpisode) and (out.episode, out.world, out.agent) == (4, "tb3/v1/9000", "astar")
    assert "obstacle" in out.reason or "occupied" in out.reason or "free" in out.reason, out.reason
    # split: the refused episode goes for every agent, the others stay
    recs = _agents(3, {"rrt": 1}, "tb3")
    refused = RefusedEpisode(1, "rrt", "tb3/v1/1", 1, "start too close")
    kept, gone = split_refused([*recs, refused])
    assert gone == [refused] and {r.world for r in kept} == {"tb3/v1/0", "tb3/v1/2"}
    assert sorted(r.agent for r in kept) == ["astar", "astar", "rrt", "rrt"]


def test_refusals_are_listed_in_the_report(tmp_path) -> None:
    recs = _agents(4, {"rrt": 1}, "clutter")
    refused = [RefusedEpisode(9, a, "clutter/v1/9", 9, "start 0.08 m from an obstacle") for a in ("astar", "rrt")]
    kept, gone = split_refused([*recs, *refused])
    paths = write_suite_outputs(kept, tmp_path, family_results(kept, n_resamples=200), refused=gone)
    md = paths["md"].read_text()
    assert md.count("clutter/v1/9: start 0.08 m from an obstacle") == 1
    assert json.loads(paths["json"].read_text())["refused"] == [
        {"episode": "clutter/v1/9", "reason": "start 0.08 m from an obstacle"}
    ]

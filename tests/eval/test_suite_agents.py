"""The agents of ``compare --suite``: ppo-map resolved or skipped with a line, the map given reaching the
planner agents (not in ``unknown``), and a tiny real run with the learned agent on the planners' episodes."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from navgym.agents import PlannerAgent
from navgym.eval import suite_agents
from navgym.eval.suite_agents import build_suite_agent, resolve_agents, suite_agent_name
from navgym.eval.suite_compare import family_results, run_suite_episodes, suite_specs
from navgym.eval.suite_report import write_suite_outputs
from navgym.scenarios import get_scenario

REPO_MODEL = Path(__file__).resolve().parents[2] / "models" / "ppo_map"


def _fake_model(d: Path, policy: str = "map") -> Path:
    d.mkdir(parents=True)
    (d / "meta.json").write_text(json.dumps({"policy": policy, "env_kwargs": {}}))
    (d / "model.zip").write_bytes(b"PK")
    return d


@pytest.mark.parametrize("family", ["office", "clutter", "tb3", "crowd", "unknown"])
def test_planner_agents_get_the_map_exactly_where_the_family_gives_it(family: str) -> None:
    ep = get_scenario(family).episode(get_scenario(family).test_seeds.start)
    for spec in ("astar", "gt-rrt"):
        agent, _kw = build_suite_agent(spec, ep)
        assert isinstance(agent, PlannerAgent)
        if family == "unknown":
            assert agent.given_map is None
        else:
            g = agent.given_map
            assert g is not None and np.array_equal(g.to_ros() == 100, ep.world.raster(g.resolution_m)[0])


def test_ppo_map_is_skipped_with_a_line_without_the_rl_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(suite_agents, "rl_missing", lambda: "torch")
    r = resolve_agents(["astar", "ppo-map"], _fake_model(tmp_path / "m"))
    assert r.specs == ["astar"] and r.models == {}
    assert r.skipped == ["ppo-map skipped: torch not installed (pip install 'navgym[rl]')"]


def test_ppo_map_is_skipped_with_a_line_without_a_default_model(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(suite_agents, "rl_missing", lambda: None)
    monkeypatch.setattr(suite_agents, "default_model_dir", lambda: None)
    r = resolve_agents(["ppo-map", "astar"])
    assert r.specs == ["astar"] and len(r.skipped) == 1 and "no model at models/ppo_map" in r.skipped[0]


def test_ppo_map_resolves_to_its_folder_and_a_bad_folder_fails_closed(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(suite_agents, "rl_missing", lambda: None)
    d = _fake_model(tmp_path / "m")
    r = resolve_agents(["astar", "ppo-map"], d)
    assert r.specs == ["astar", f"ppo-map:{d.resolve()}"] and r.skipped == []
    assert [suite_agent_name(s) for s in r.specs] == ["astar", "ppo-map"]
    with pytest.raises(FileNotFoundError, match=r"meta\.json and model\.zip"):
        resolve_agents(["ppo-map"], tmp_path / "nowhere")  # a folder the user typed is never skipped
    with pytest.raises(ValueError, match="'vector' policy, not 'map'"):
        resolve_agents(["ppo-map"], _fake_model(tmp_path / "v", policy="vector"))
    with pytest.raises(ValueError, match="'ppo-map' is not among"):
        resolve_agents(["astar"], d)
    with pytest.raises(ValueError, match="unknown agent 'ppo-mapp'"):
        resolve_agents(["ppo-mapp"])


@pytest.mark.rl
def test_a_tiny_run_puts_ppo_map_on_the_planners_episodes(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("torch")
    if not (REPO_MODEL / "model.zip").is_file():
        pytest.skip(f"no map policy at {REPO_MODEL}")
    r = resolve_agents(["astar", "ppo-map"], REPO_MODEL)
    specs = [dataclasses.replace(s, max_steps=20) for s in suite_specs(["tb3"], 2)]
    recs, refused = run_suite_episodes(specs, r.specs, workers=1, progress=False)
    assert refused == []
    by = {a: [x for x in recs if x.agent == a] for a in ("astar", "ppo-map")}
    assert [x.agent for x in recs] == ["astar"] * 2 + ["ppo-map"] * 2
    key = lambda x: (x.world, x.seed, x.start_xy, x.goal_xy)  # noqa: E731
    assert [key(x) for x in by["ppo-map"]] == [key(x) for x in by["astar"]]
    for x in by["ppo-map"]:
        ep = get_scenario("tb3").episode(x.seed)
        assert np.allclose(x.start_xy, ep.start[:2]) and np.allclose(x.goal_xy, ep.goal[:2])
        assert x.steps <= 20
    (fr,) = family_results(recs, "astar", n_resamples=200)
    assert [row["agent"] for row in fr.rows] == ["astar", "ppo-map"] and list(fr.pairs) == ["ppo-map"]
    assert fr.pairs["ppo-map"].mcnemar.n == 2
    paths = write_suite_outputs(recs, tmp_path, [fr])
    assert "| ppo-map | 2 |" in paths["md"].read_text()
    assert paths["png_tb3"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_report_says_which_agent_was_skipped_and_where_the_map_was_given(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from navgym.eval.suite_report import run_suite_compare
    from tests.eval.test_suite_compare import _agents

    monkeypatch.setattr(suite_agents, "rl_missing", lambda: "stable_baselines3 and torch")
    ran: list[list[str]] = []

    def fake_run(specs: object, agents: list[str], **kw: object) -> tuple[list[object], list[object]]:
        ran.append(list(agents))
        return [r for r in _agents(3, {"gt-astar": 1}, "office") if r.agent in agents], []

    monkeypatch.setattr("navgym.eval.suite_report.run_suite_episodes", fake_run)
    md = run_suite_compare(tmp_path, ["astar", "gt-astar", "ppo-map"], families=["office"], per_family=3)
    assert ran == [["astar", "gt-astar"]]
    assert "ppo-map skipped: stable_baselines3 and torch not installed (pip install 'navgym[rl]')." in md
    assert "Map given in advance (planner agents plan on the world's static map from the first step): office;" in md
    doc = json.loads((tmp_path / "suite.json").read_text())
    assert doc["agents"] == ["astar", "gt-astar"] and doc["map_given"] == {"office": True}
    assert doc["skipped"] and doc["models"] == {}

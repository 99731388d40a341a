"""`navgym train --algo ppo-map`: the curriculum schedule (stage switch at the configured step), the per-family
step budget, the training-seed checks (held-out seeds refused, also by the CLI), and a 64-step smoke train whose
saved model reloads as an agent acting exactly as SB3 does on the normalised observation (extra: rl)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import navgym  # noqa: F401
from navgym.agents.map_policy import PPO_MAP_YAML, ScenarioCurriculum, check_train_seeds, map_observation
from navgym.agents.rl_obs import unit_to_action
from navgym.agents.train import CurriculumStage, parse_stages, stage_index, train_map_policy
from navgym.cli import main
from navgym.scenarios import get_scenario

pytestmark = pytest.mark.rl


def test_the_stage_in_force_switches_exactly_at_its_step() -> None:
    stages = parse_stages([{"at_step": 0, "weights": {"tb3": 1}}, {"at_step": 30_000, "weights": {"office": 2}}])
    assert stages[1] == CurriculumStage(30_000, {"office": 2.0})
    assert [stage_index(stages, s) for s in (0, 29_999, 30_000, 10**9)] == [0, 0, 1, 1]


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        ([{"at_step": 5, "weights": {"tb3": 1}}], "start at step 0"),
        ([{"at_step": 0, "weights": {"tb3": 1}}, {"at_step": 0, "weights": {"tb3": 1}}], "strictly increase"),
        ([{"at_step": 0, "weights": {"tb3": 0}}], "positive sum"),
        ([{"at_step": 0, "weights": {"tb3": -1}}], "finite values >= 0"),
        ([{"at_step": -1, "weights": {"tb3": 1}}], "integer >= 0"),
        ([{"at_step": 0}], "at_step and weights"),
    ],
)
def test_bad_stages_are_refused(raw: list[dict[str, Any]], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_stages(raw)


def test_the_packaged_schedule_starts_with_tb3_then_adds_office() -> None:
    entry = yaml.safe_load(PPO_MAP_YAML.read_text())["EKFNavFast-v0"]
    stages = parse_stages(entry["curriculum_stages"])
    assert stages[0].weights == {"tb3": 1.0} and "office" in stages[-1].weights and stages[-1].at_step > 0
    assert entry["env_kwargs"]["max_episode_steps"] >= get_scenario("office").settings.max_steps


def test_held_out_seeds_are_refused() -> None:
    fams = [get_scenario(f) for f in ("tb3", "office")]
    assert check_train_seeds((0, 200), fams) == (0, 200)
    with pytest.raises(ValueError, match=r"overlap the held-out seeds \[9000, 10000\)"):
        check_train_seeds((8990, 9010), fams)
    with pytest.raises(ValueError, match="0 <= start < stop"):
        check_train_seeds((10, 10), fams)
    with pytest.raises(ValueError, match=r"inside \[0, 9000\)"):
        check_train_seeds((10_000, 10_010), fams)


def test_the_cli_rejects_a_held_out_seed_range_before_training(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--algo", "ppo-map", "--train-seeds", "8990:9010", "--out", "/nonexistent/x"]) == 1
    err = capsys.readouterr().err
    assert "held-out seeds [9000, 10000)" in err and "[8990, 9010)" in err
    assert main(["train", "--algo", "ppo-map", "--train-seeds", "a:b"]) == 1
    assert "START:STOP" in capsys.readouterr().err
    assert main(["train", "--algo", "ppo", "--train-seeds", "0:10"]) == 1
    assert "only with --algo ppo-map" in capsys.readouterr().err


class _EndlessEnv(gym.Env):
    """Accepts the curriculum's reset options and never ends an episode by itself."""

    observation_space = gym.spaces.Box(-1, 1, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.options = options
        return np.zeros(1, np.float32), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return np.zeros(1, np.float32), 1.0, False, False, {"is_success": False}


@pytest.mark.parametrize("family", ["tb3", "office"])
def test_each_episode_is_cut_at_its_family_budget(family: str) -> None:
    cur = ScenarioCurriculum(_EndlessEnv(), families=("tb3", "office"), weights={family: 1.0}, seeds=(0, 1))
    cur.reset(seed=0)
    budget = get_scenario(family).settings.max_steps
    for i in range(1, budget + 1):
        _o, _r, term, trunc, info = cur.step(np.zeros(1, np.float32))
        assert not term and trunc == (i == budget)
    ep = info["curriculum_episode"]
    assert ep["family"] == family and ep["length"] == budget and ep["return"] == float(budget)
    assert ep["key"] == f"{family}/v{get_scenario(family).version}/0"
    with pytest.raises(ValueError, match="weights must map families"):
        cur.set_weights({"crowd": 1.0})


def test_a_64_step_train_switches_stage_at_its_step_and_reloads_acting_the_same(tmp_path: Path) -> None:
    from navgym.agents.map_agent import MapSB3Agent

    table = yaml.safe_load(PPO_MAP_YAML.read_text())
    entry = table["EKFNavFast-v0"]
    entry.update(n_steps=16, batch_size=16, n_epochs=1)
    entry["curriculum_stages"] = [{"at_step": 0, "weights": {"tb3": 1.0}}, {"at_step": 32, "weights": {"tb3": 2.0}}]
    small = tmp_path / "small.yml"
    small.write_text(yaml.safe_dump(table))
    out = tmp_path / "run"
    res = train_map_policy(timesteps=64, n_envs=1, hyperparams=small, out=out, train_seeds=(0, 2))
    assert res.timesteps == 64 and res.curve_csv.read_text().startswith("step,stage,family")
    meta = json.loads((out / "meta.json").read_text())
    assert meta["stage_switches"] == [{"step": 0, "stage": 0}, {"step": 32, "stage": 1}]
    assert meta["policy"] == "map" and meta["train_seeds"] == [0, 2] and res.curve_png.stat().st_size > 0

    agent = MapSB3Agent.load(out)
    env = gym.make("EKFNavFast-v0", **agent.env_kwargs)
    try:
        obs, info = env.reset(seed=3)
        agent.reset(env, obs, info)
        model = PPO.load(out / "model.zip", device="cpu")
        vn = VecNormalize.load(str(out / "vecnormalize.pkl"), venv=_one_env(agent.env_kwargs))
        for _ in range(5):
            o = {k: v[None] for k, v in map_observation(obs, agent.n_sectors).items()}
            ref, _ = model.predict(vn.normalize_obs(o), deterministic=True)
            a = agent.act(obs)
            assert np.array_equal(a, unit_to_action(ref[0], env.action_space))
            obs, *_rest = env.step(a)
        vn.venv.close()
    finally:
        env.close()


def _one_env(env_kwargs: dict[str, Any]) -> Any:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from navgym.agents.map_policy import wrap_map_env

    return DummyVecEnv([lambda: wrap_map_env(gym.make("EKFNavFast-v0", **env_kwargs))])


def test_a_seed_the_generator_cannot_build_is_skipped_and_never_drawn_again() -> None:
    import dataclasses

    cur = ScenarioCurriculum(_EndlessEnv(), families=("tb3",), seeds=(0, 2))
    real = cur.scenarios["tb3"]
    calls: list[int] = []

    def flaky(seed: int) -> Any:
        calls.append(seed)
        if seed == 1:
            raise RuntimeError("tb3: no episode satisfied the constraints")
        return real.generate(seed)

    cur.scenarios["tb3"] = dataclasses.replace(real, generate=flaky)
    cur.reset(seed=0)
    for _ in range(8):
        cur.reset()
        assert cur.last_key.endswith("/0")
    assert calls.count(1) == 1 and calls.count(0) == 1  # the bad seed tried once, the good one generated once
    cur.scenarios["tb3"] = dataclasses.replace(real, generate=lambda s: flaky(1))
    cur._cache.clear()
    with pytest.raises(RuntimeError, match="gave no episode"):
        cur.reset()

"""The map-seeing policy: observation adapter, features extractor (shapes, gradients, the map matters),
the scenario curriculum, and PPO built from ppo_map.yml (extra: rl)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import gymnasium as gym
import torch
import yaml
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.preprocessing import preprocess_obs

import navgym  # noqa: F401
from navgym.agents.map_policy import (
    PPO_MAP_YAML,
    MapFeaturesExtractor,
    MapObservation,
    ScenarioCurriculum,
    build_map_ppo,
    wrap_map_env,
)

pytestmark = pytest.mark.rl
N = 64


@pytest.fixture(scope="module")
def env() -> gym.Env:
    e = wrap_map_env(gym.make("EKFNavFast-v0", local_map_size=N, local_map_resolution_m=0.1))
    yield e
    e.close()


def _batch(env: gym.Env, n: int) -> dict[str, torch.Tensor]:
    obs, _ = env.reset(seed=1)
    out = [obs]
    for _ in range(n - 1):
        o, *_rest = env.step(env.action_space.sample())
        out.append(o)
    raw = {k: torch.as_tensor(np.stack([o[k] for o in out])) for k in out[0]}
    return preprocess_obs(raw, env.observation_space)  # type: ignore[return-value]


def test_the_observation_keeps_the_estimate_and_adds_the_map(env: gym.Env) -> None:
    space = env.observation_space
    assert space[MAP_KEY := "local_map"].shape == (1, N, N) and space[MAP_KEY].dtype == np.uint8
    assert set(space.spaces) == {"scan", "goal", "last_action", "pose_std", "local_map"}
    obs, _ = env.reset(seed=0)
    assert space.contains(obs)
    assert 128 in obs["local_map"]  # unobserved cells are 128
    check_env(env, warn=True)
    with pytest.raises(ValueError, match="local_map_size > 0"):
        MapObservation(gym.make("EKFNavFast-v0"))


def test_forward_shapes_and_gradients_reach_every_layer(env: gym.Env) -> None:
    torch.manual_seed(0)
    fx = MapFeaturesExtractor(env.observation_space, map_features=32, vector_features=16)
    x = _batch(env, 5)
    assert x["local_map"].max() <= 1.0  # SB3 scaled the image
    f = fx(x)
    assert f.shape == (5, 48) and fx.features_dim == 48
    (f**2).sum().backward()
    for name, p in fx.named_parameters():
        assert p.grad is not None and torch.any(p.grad != 0), name


def test_the_features_depend_on_the_map_and_on_the_goal(env: gym.Env) -> None:
    torch.manual_seed(0)
    fx = MapFeaturesExtractor(env.observation_space)
    x = _batch(env, 2)
    base = fx(x)
    walled = {**x, "local_map": x["local_map"].clone()}
    walled["local_map"][:, :, : N // 2, N // 2 - 2 : N // 2 + 2] = 1.0  # a wall straight ahead
    f_map = fx(walled)
    assert not torch.allclose(f_map[:, :128], base[:, :128]) and torch.allclose(f_map[:, 128:], base[:, 128:])
    turned = {**x, "goal": x["goal"] * torch.tensor([1.0, -1.0, -1.0])}
    f_goal = fx(turned)
    assert torch.allclose(f_goal[:, :128], base[:, :128]) and not torch.allclose(f_goal[:, 128:], base[:, 128:])


def test_bad_spaces_are_refused(env: gym.Env) -> None:
    no_map = gym.spaces.Dict({k: v for k, v in env.observation_space.spaces.items() if k != "local_map"})
    with pytest.raises(ValueError, match="local_map"):
        MapFeaturesExtractor(no_map)
    with pytest.raises(ValueError, match="three channel counts"):
        MapFeaturesExtractor(env.observation_space, channels=(8, 8))


def test_the_curriculum_plays_training_seed_episodes_of_the_suite() -> None:
    base = gym.make("EKFNavFast-v0", local_map_size=N)
    cur = ScenarioCurriculum(
        base, families=("tb3", "clutter"), base="tb3", p_mix_max=1.0, ramp_episodes=0, pool_seeds=3
    )
    try:
        keys = []
        for i in range(4):
            _obs, info = cur.reset(seed=7 if i == 0 else None)
            keys.append(cur.last_key)
            fam, _v, seed = cur.last_key.split("/")
            assert fam == "clutter" and int(seed) in range(3)  # training seeds, never 9000+
            ep = cur.scenarios["clutter"].episode(int(seed))
            assert np.allclose(info["start_pose"][:2], ep.start[:2])
        again = ScenarioCurriculum(
            gym.make("EKFNavFast-v0", local_map_size=N),
            families=("tb3", "clutter"),
            p_mix_max=1.0,
            ramp_episodes=0,
            pool_seeds=3,
        )
        again.reset(seed=7)
        assert again.last_key == keys[0]  # seeded
        again.close()
    finally:
        cur.close()
    with pytest.raises(ValueError, match="map-not-given"):
        ScenarioCurriculum(gym.make("EKFNavFast-v0", local_map_size=N), families=("tb3", "unknown"))


def test_ppo_builds_from_the_yaml_and_learns_a_few_steps(tmp_path: Path) -> None:
    table = yaml.safe_load(PPO_MAP_YAML.read_text())
    entry = table["EKFNavFast-v0"]
    assert entry["env_kwargs"]["local_map_size"] == N
    entry.update(n_steps=32, batch_size=16, n_epochs=1)
    entry["env_wrapper"][1]["navgym.agents.map_policy.ScenarioCurriculum"].update(families=["tb3"], pool_seeds=2)
    small = tmp_path / "ppo_map_small.yml"
    small.write_text(yaml.safe_dump(table))
    model, venv = build_map_ppo(n_envs=1, subproc=False, hyperparams=small)
    try:
        assert isinstance(model.policy.features_extractor, MapFeaturesExtractor)
        assert torch.get_num_threads() == 1  # two threads on the shared 2-core machine: 15x slower acting
        before = [p.detach().clone() for p in model.policy.features_extractor.parameters()]
        model.learn(total_timesteps=32)
        after = list(model.policy.features_extractor.parameters())
        assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))  # PPO updated the CNN/MLP
        obs = venv.reset()
        action, _ = model.predict(obs, deterministic=True)
        assert action.shape == (1, 2) and np.all(np.abs(action) <= 1.0)
        assert venv.norm_obs_keys == ["scan", "goal", "last_action", "pose_std"]  # the image is not normalised
    finally:
        venv.close()
    with pytest.raises(ValueError, match="torch_threads"):
        build_map_ppo(n_envs=1, subproc=False, hyperparams=small, torch_threads=0)

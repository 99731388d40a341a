"""The SB3 baseline: env checks, a short training run, save/reload/act (extra: rl)."""

from __future__ import annotations

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")
import gymnasium as gym  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402

import navgym  # noqa: E402,F401
from navgym.agents.rl_obs import RLObservation, sector_min, transform_observation, unit_to_action  # noqa: E402

pytestmark = pytest.mark.rl


def test_sector_min_counts_no_return_as_max_range() -> None:
    scan = np.zeros(360)
    scan[5] = 1.75  # one return in sector 0
    s = sector_min(scan, 36)
    assert s[0] == pytest.approx(0.5)
    assert np.all(s[1:] == 1.0)
    with pytest.raises(ValueError, match="divisible"):
        sector_min(np.zeros(359), 36)


def test_unit_to_action_inverts_rescale() -> None:
    space = gym.spaces.Box(np.array([-0.22, -2.84], np.float32), np.array([0.22, 2.84], np.float32))
    assert np.allclose(unit_to_action(np.array([-1.0, 1.0]), space), [-0.22, 2.84])
    assert np.allclose(unit_to_action(np.array([0.0, 0.0]), space), [0.0, 0.0], atol=1e-7)
    assert np.allclose(unit_to_action(np.array([5.0, -5.0]), space), [0.22, -2.84])  # clipped


def test_transform_observation_reads_only_the_estimate() -> None:
    obs = {
        "scan": np.full(360, 0.0, np.float32),
        "goal_polar": np.array([10.0, np.pi / 2]),
        "pose_cov": np.diag([0.04, 0.09, 0.01]),
        "last_action": np.array([0.11, -1.42]),
    }
    o = transform_observation(obs, 36)
    assert np.allclose(o["goal"], [1.0, 0.0, 1.0], atol=1e-6)
    assert np.allclose(o["pose_std"], [0.2, 0.3, 0.1], atol=1e-6)
    assert np.allclose(o["last_action"], [0.5, -0.5], atol=1e-6)


def test_sb3_check_env_on_the_training_env() -> None:
    from navgym.agents.sb3 import wrap_for_rl

    env = wrap_for_rl(gym.make("EKFNavFast-v0"))
    try:
        assert isinstance(env.unwrapped, gym.Env)
        assert isinstance(env.env, RLObservation)
        check_env(env, warn=True)
    finally:
        env.close()


def test_short_training_saves_a_model_that_reloads_and_acts(tmp_path) -> None:
    from navgym.agents.sb3 import SB3Agent, train

    res = train(
        "EKFNavFast-v0",
        "ppo",
        timesteps=2048,
        n_envs=2,
        seed=3,
        out_dir=tmp_path,
        eval_freq=1024,
        eval_episodes=1,
        subproc=False,
        progress=False,
    )
    assert res.model_path.exists() and (tmp_path / "vecnormalize.pkl").exists()
    assert res.eval_log is not None
    agent = SB3Agent.load(tmp_path)
    env = gym.make("EKFNavFast-v0", max_episode_steps=20)
    try:
        obs, info = env.reset(seed=5)
        agent.reset(env, obs, info)
        a1 = agent.act(obs)
        assert env.action_space.contains(a1)
        # deterministic policy: the same observation gives the same action
        assert np.array_equal(a1, agent.act(obs))
        obs, *_ = env.step(a1)
        # a second load of the same files acts identically on the same observation
        again = SB3Agent.load(tmp_path)
        again.reset(env, obs, info)
        assert np.array_equal(agent.act(obs), again.act(obs))
    finally:
        env.close()

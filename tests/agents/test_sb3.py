"""The SB3 baseline: env checks, a short training run, save/reload/act (extra: rl)."""

from __future__ import annotations

from pathlib import Path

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


def _hyperparams_with(tmp_path: Path, key: str, value: str) -> Path:
    """The shipped PPO entry for EKFNavFast-v0 with one key replaced, as a temporary YAML."""
    import yaml

    from navgym.agents.sb3 import HYPERPARAMS_DIR

    table = yaml.safe_load((HYPERPARAMS_DIR / "ppo.yml").read_text(encoding="utf-8"))
    entry = {**table["EKFNavFast-v0"], key: value}
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"EKFNavFast-v0": entry}), encoding="utf-8")
    return path


@pytest.fixture
def vec_env_spy(monkeypatch: pytest.MonkeyPatch) -> tuple[list[object], list[object]]:
    """(created, closed): every VecEnv train() builds, and every DummyVecEnv closed."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from navgym.agents import sb3 as mod

    created: list[object] = []
    closed: list[object] = []
    real_make, real_close = mod.make_rl_vec_env, DummyVecEnv.close

    def make(*args: object, **kwargs: object) -> object:
        venv = real_make(*args, **kwargs)
        created.append(venv)
        return venv

    def close(self: DummyVecEnv) -> None:
        closed.append(self)
        real_close(self)

    monkeypatch.setattr(mod, "make_rl_vec_env", make)
    monkeypatch.setattr(DummyVecEnv, "close", close)
    return created, closed


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("policy_kwargs", "dict(no_such_option=1)"),  # the algorithm's constructor raises
        ("normalize", "{'no_such_option': True}"),  # VecNormalize raises, after both envs exist
    ],
)
def test_failed_setup_closes_every_env(
    tmp_path: Path, vec_env_spy: tuple[list[object], list[object]], key: str, value: str
) -> None:
    from navgym.agents.sb3 import train

    created, closed = vec_env_spy
    with pytest.raises(TypeError, match="no_such_option"):
        train(
            "EKFNavFast-v0",
            "ppo",
            timesteps=64,
            n_envs=2,
            out_dir=tmp_path / "run",
            hyperparams=_hyperparams_with(tmp_path, key, value),
            subproc=False,
            progress=False,
        )
    assert len(created) == 2  # the training and the evaluation VecEnv
    assert all(any(c is v for c in closed) for v in created)
    assert not (tmp_path / "run" / "model.zip").exists()


def test_failure_during_learn_closes_envs_and_progress_bar(
    tmp_path: Path, vec_env_spy: tuple[list[object], list[object]], monkeypatch: pytest.MonkeyPatch
) -> None:
    import tqdm.auto

    from navgym.agents import sb3 as mod

    created, closed = vec_env_spy
    bars: list[object] = []
    bars_closed: list[object] = []

    class SpyBar(tqdm.auto.tqdm):
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)
            bars.append(self)

        def close(self) -> None:
            bars_closed.append(self)
            super().close()

    def failing_step(self: object) -> bool:
        raise RuntimeError("simulated failure inside learn")

    monkeypatch.setattr(tqdm.auto, "tqdm", SpyBar)
    monkeypatch.setattr(mod._TqdmCallback, "_on_step", failing_step)
    with pytest.raises(RuntimeError, match="simulated failure inside learn"):
        mod.train("EKFNavFast-v0", "ppo", timesteps=64, n_envs=1, out_dir=tmp_path, subproc=False, progress=True)
    assert len(created) == 2 and all(any(c is v for c in closed) for v in created)
    assert len(bars) == 1 and bars[0] in bars_closed


def test_committed_pretrained_policy_loads_and_acts() -> None:
    """models/ppo_tb3 (PPO, 300k steps on EKFNavFast-v0, seed 0; see README) loads and acts in bounds."""
    from pathlib import Path

    from navgym.agents.sb3 import SB3Agent

    model_dir = Path(__file__).resolve().parents[2] / "models" / "ppo_tb3"
    if not (model_dir / "model.zip").exists():
        pytest.skip("no committed model in this checkout")
    agent = SB3Agent.load(model_dir)
    env = gym.make("EKFNavFast-v0", max_episode_steps=5)
    try:
        obs, info = env.reset(seed=11)
        agent.reset(env, obs, info)
        for _ in range(5):
            a = agent.act(obs)
            assert env.action_space.contains(a)
            obs, _r, term, trunc, info = env.step(a)
            if term or trunc:
                break
    finally:
        env.close()


def test_evaluate_cli_runs_a_saved_model(tmp_path, capsys) -> None:
    """`navgym evaluate MODEL` loads a training output folder and reports a success rate."""
    from navgym.agents.sb3 import train
    from navgym.cli import main

    train(
        "EKFNavFast-v0",
        "ppo",
        timesteps=512,
        n_envs=1,
        seed=1,
        out_dir=tmp_path,
        eval_freq=10_000,
        eval_episodes=1,
        subproc=False,
        progress=False,
    )
    capsys.readouterr()
    args = ["evaluate", str(tmp_path), "--backend", "kinematic", "--episodes", "1", "--seed", "3", "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "success" in out and "over 1 episodes" in out
    # a folder that is not a training output: one line on stderr naming meta.json, exit status 1
    assert main(["evaluate", str(tmp_path / "nowhere")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "meta.json" in err and "Traceback" not in err


def test_normalize_scales_the_keys_with_statistics_and_passes_the_others() -> None:
    """VecNormalize's rule on hand numbers: (v - mean) / sqrt(var + eps) clipped to +-clip_obs, only for the
    keys it has statistics for (the map policy's image has none and must arrive as it was)."""
    from types import SimpleNamespace

    from navgym.agents.sb3 import SB3Agent

    rms = {"a": SimpleNamespace(mean=np.array([1.0, 2.0]), var=np.array([4.0, 1.0]))}
    agent = SB3Agent(None, obs_rms=rms, clip_obs=1.5, epsilon=0.0)  # type: ignore[arg-type]
    img = np.full((2, 2), 200, dtype=np.uint8)
    out = agent._normalize({"a": np.array([3.0, 10.0]), "img": img})
    np.testing.assert_array_equal(out["a"], np.array([1.0, 1.5], dtype=np.float32))  # (3-1)/2; 8 clipped to 1.5
    assert out["a"].dtype == np.float32
    assert out["img"] is img
    assert SB3Agent(None)._normalize({"a": np.zeros(2)})["a"].tolist() == [0.0, 0.0]  # type: ignore[arg-type]

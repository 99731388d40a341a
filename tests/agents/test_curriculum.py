"""RampedCurriculum: the share both curricula ramp over the first resets, and the reset-seeded generator."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from navgym.agents.curriculum import RampedCurriculum


class _Env(gym.Env[np.ndarray, np.ndarray]):
    observation_space = gym.spaces.Box(0.0, 1.0, (1,))
    action_space = gym.spaces.Box(0.0, 1.0, (1,))


@pytest.mark.parametrize(("episodes", "share"), [(0, 0.0), (1, 0.15), (2, 0.3), (4, 0.6), (40, 0.6)])
def test_share_grows_linearly_then_holds(episodes: int, share: float) -> None:
    cur = RampedCurriculum(_Env(), ramp_episodes=4)
    cur.episodes = episodes
    assert cur.ramped(0.6) == pytest.approx(share, abs=1e-12)  # 0.6 * min(1, episodes / 4)


def test_no_ramp_gives_the_full_share_at_once() -> None:
    cur = RampedCurriculum(_Env(), ramp_episodes=0)
    assert cur.ramped(0.6) == 0.6


def test_reseed_fixes_the_draws_and_none_keeps_the_generator() -> None:
    cur = RampedCurriculum(_Env(), ramp_episodes=1)
    cur.reseed(7)
    a = cur._rng.random(3)
    cur.reseed(7)
    np.testing.assert_array_equal(cur._rng.random(3), a)
    rng = cur._rng
    cur.reseed(None)
    assert cur._rng is rng


class _Recorder(_Env):
    def __init__(self) -> None:
        self.calls: list[tuple[int | None, dict]] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        self.calls.append((seed, dict(options or {})))
        return np.zeros(1, dtype=np.float32), {}


class _Pick(RampedCurriculum):
    def episode_options(self, options: dict) -> dict:
        return {"world": f"w{self.episodes}", "draw": float(self._rng.random()), **options}


def test_reset_chooses_counts_and_passes_the_callers_options_over_its_own() -> None:
    env = _Recorder()
    cur = _Pick(env, ramp_episodes=1)
    cur.reset(seed=3)
    cur.reset(options={"world": "mine"})
    assert cur.episodes == 2
    (s0, o0), (s1, o1) = env.calls
    assert (s0, o0["world"], s1, o1["world"]) == (3, "w0", None, "mine")  # counted after choosing
    assert o0["draw"] == np.random.default_rng(3).random()  # seeded by the first reset
    with pytest.raises(NotImplementedError):
        RampedCurriculum(_Env(), ramp_episodes=0).reset()

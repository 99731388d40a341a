"""RL adapters that need no torch: the world curriculum."""

from __future__ import annotations

import gymnasium as gym
import pytest

import navgym  # noqa: F401
from navgym.agents.rl_obs import WorldCurriculum


class _Recorder(gym.Wrapper):
    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.worlds: list[str] = []

    def reset(self, *, seed=None, options=None):  # type: ignore[no-untyped-def]
        self.worlds.append((options or {}).get("world", "?"))
        return self.env.reset(seed=seed, options=options)


def _run(seed: int, n: int, **kw: object) -> list[str]:
    rec = _Recorder(gym.make("EKFNavFast-v0", max_episode_steps=2))
    env = WorldCurriculum(rec, **kw)  # type: ignore[arg-type]
    try:
        env.reset(seed=seed)
        for _ in range(n - 1):
            env.reset()
        return rec.worlds
    finally:
        env.close()


def test_curriculum_ramps_from_the_base_world_to_random_rooms() -> None:
    worlds = _run(0, 60, p_random_max=1.0, ramp_episodes=40, n_random_worlds=50)
    assert worlds[0] == "turtlebot3_world"  # share 0 at the start
    assert all(w.startswith("random-") for w in worlds[40:])  # share 1 after the ramp
    early = sum(w.startswith("random-") for w in worlds[:20])
    late = sum(w.startswith("random-") for w in worlds[20:40])
    assert early < late
    assert all(int(w.split("-")[1]) < 50 for w in worlds if w.startswith("random-"))  # never held-out worlds


def test_curriculum_is_seeded() -> None:
    kw = {"p_random_max": 0.5, "ramp_episodes": 0, "n_random_worlds": 1000}
    assert _run(3, 12, **kw) == _run(3, 12, **kw)
    assert _run(3, 12, **kw) != _run(4, 12, **kw)


def test_curriculum_rejects_bad_settings() -> None:
    env = gym.make("EKFNavFast-v0")
    try:
        with pytest.raises(ValueError, match="p_random_max"):
            WorldCurriculum(env, p_random_max=1.5)
        with pytest.raises(ValueError, match="n_random_worlds"):
            WorldCurriculum(env, n_random_worlds=9001)
    finally:
        env.close()

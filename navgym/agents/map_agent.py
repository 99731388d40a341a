"""The trained map policy (``navgym train --algo ppo-map``) as an agent, and its score on held-out episodes of
the scenario suite (issue 15). Extra: rl.

:class:`MapSB3Agent` acts on raw ``EKFNav`` observations (with ``local_map``) through the same API as
``SB3Agent``; :func:`run_suite_episodes` plays the held-out (``test``) episodes of one family with the
model's env settings and the family's own step budget, one record per episode.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
from numpy.typing import NDArray
from stable_baselines3 import PPO

import navgym  # noqa: F401  (registers the env ids)
from navgym.agents.map_policy import map_observation
from navgym.agents.sb3 import SB3Agent
from navgym.scenarios import get_scenario

log = logging.getLogger(__name__)


class MapSB3Agent(SB3Agent):
    """A saved map policy: the observation gains ``local_map``; only the vector keys have VecNormalize
    statistics (``norm_obs_keys``), so ``SB3Agent``'s scaling leaves the image to SB3 itself."""

    @classmethod
    def load(cls, model_dir: str | Path, name: str | None = None) -> MapSB3Agent:
        d, meta, obs_rms, clip = cls.read_model_folder(model_dir, "a `navgym train --algo ppo-map` output")
        if meta.get("policy") != "map":
            raise ValueError(f"{d} holds a {meta.get('policy', 'vector')!r} policy, not 'map' (use SB3Agent)")
        model = PPO.load(d / "model.zip", device="cpu")
        agent = cls(
            model,
            n_sectors=int(meta["wrapper"].get("n_sectors", 36)),
            obs_rms=obs_rms,
            clip_obs=clip,
            name=name or "sb3-ppo-map",
        )
        agent.env_kwargs = {k: v for k, v in dict(meta.get("env_kwargs") or {}).items() if k != "max_episode_steps"}
        return agent

    env_kwargs: dict[str, Any] = {}  # noqa: RUF012  (the env settings the model was trained with; set by load)

    def _features(self, obs: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        return map_observation(obs, self.n_sectors)


@dataclass(frozen=True)
class SuiteEpisode:
    key: str
    success: bool
    collision: bool
    timeout: bool
    steps: int
    path_length_m: float  # the episode's shortest path (the suite's)


def run_suite_episodes(
    agent: MapSB3Agent,
    family: str,
    n: int,
    *,
    first: int = 0,
    env_id: str = "EKFNavFast-v0",
) -> list[SuiteEpisode]:
    """The first ``n`` held-out (``test``) episodes of ``family`` (from index ``first``), each in a fresh env
    with the model's env settings, the episode's world/start/goal and the family's step budget."""
    sc = get_scenario(family)
    if not sc.map_given:
        raise ValueError(f"family {family!r} does not give the map; the map policy is scored on map-given families")
    out: list[SuiteEpisode] = []
    for ep in sc.episodes("test", n, first):
        env = gym.make(env_id, max_episode_steps=ep.settings.max_steps, **agent.env_kwargs)
        try:
            opts = {"world": ep.world, "start": tuple(ep.start), "goal": tuple(ep.goal)}
            obs, info = env.reset(seed=ep.seed, options=opts)
            agent.reset(env, obs, info)
            steps, terminated, truncated = 0, False, False
            while not (terminated or truncated):
                obs, _r, terminated, truncated, info = env.step(agent.act(obs))
                steps += 1
            rec = SuiteEpisode(
                ep.key,
                bool(info.get("is_success", False)),
                bool(info.get("collision", False)),
                bool(truncated and not terminated),
                steps,
                float(ep.path_length_m),
            )
        finally:
            env.close()
        log.info("%s: success %s collision %s steps %d", rec.key, rec.success, rec.collision, rec.steps)
        out.append(rec)
    return out

"""A learned baseline that sees the map: a small CNN over the SLAM wrapper's egocentric ``local_map`` plus an
MLP over the scan sectors, the goal and the rest of ``RLObservation``, as an SB3 features extractor (issue 15).

Pieces (torch is imported here, in ``navgym.agents``, with the ``rl`` extra):

* :class:`MapObservation`: EKFNav observation -> ``RLObservation``'s keys + ``local_map`` as a (1, N, N) uint8
  image (SB3 scales image spaces to [0, 1] before the extractor; 128 = never observed becomes ~0.5);
* :class:`MapFeaturesExtractor`: CNN(local_map) ++ MLP(scan, goal, last_action, pose_std) -> features;
* :class:`ScenarioCurriculum` (in ``navgym.agents.curriculum``, importable from here): each reset draws a
  training-seed episode of the suite (``navgym.scenarios``), from ``tb3`` only towards a mix of families over
  ``ramp_episodes`` resets;
* :func:`make_map_vec_env` / :func:`build_map_ppo`: the vectorised env and the PPO model of ``ppo_map.yml``.

``navgym train --algo ppo-map`` (``navgym.agents.train.train_map_policy``) trains it with the YAML's curriculum
stages; :class:`navgym.agents.map_agent.MapSB3Agent` plays a saved model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.wrappers import RescaleAction
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize
from torch import nn

import navgym  # noqa: F401  (registers the env ids in worker processes)
from navgym.agents.curriculum import ScenarioCurriculum, check_train_seeds  # importable from here (the YAML)
from navgym.agents.rl_obs import RLObservation, transform_observation
from navgym.agents.sb3 import HYPERPARAMS_DIR, load_hyperparams

__all__ = [
    "MAP_KEY",
    "PPO_MAP_YAML",
    "VECTOR_KEYS",
    "MapFeaturesExtractor",
    "MapObservation",
    "ScenarioCurriculum",
    "build_map_ppo",
    "check_train_seeds",
    "make_map_vec_env",
    "map_observation",
    "wrap_map_env",
]

MAP_KEY = "local_map"
VECTOR_KEYS = ("scan", "goal", "last_action", "pose_std")  # RLObservation's keys, in the MLP's input order
PPO_MAP_YAML = HYPERPARAMS_DIR / "ppo_map.yml"


def _shape(space: spaces.Space[Any]) -> tuple[int, ...]:
    return tuple(int(v) for v in (space.shape or ()))


class MapObservation(gym.ObservationWrapper):
    """EKFNav observation (with ``local_map_size`` = N > 0) -> ``RLObservation``'s Dict + ``local_map`` (1, N, N)
    uint8, the wrapper's egocentric P(occupied) x 255 (row 0 ahead, column 0 left, 128 unknown)."""

    def __init__(self, env: gym.Env, n_sectors: int = 36) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or MAP_KEY not in space.spaces:
            raise ValueError(
                f"MapObservation needs an EKFNav env with local_map_size > 0 (a {MAP_KEY!r} key), got {space}"
            )
        n = int(_shape(space.spaces[MAP_KEY])[0])
        base = RLObservation(env, n_sectors=n_sectors).observation_space  # the same vector keys and bounds
        if not isinstance(base, spaces.Dict):
            raise TypeError(f"RLObservation's space must be a Dict, got {base}")
        self.n_sectors = int(n_sectors)
        self.observation_space = spaces.Dict(
            {**base.spaces, MAP_KEY: spaces.Box(0, 255, (1, n, n), np.uint8)}  # channel-first image
        )

    def observation(self, observation: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        return map_observation(observation, self.n_sectors)


def map_observation(obs: Mapping[str, Any], n_sectors: int) -> dict[str, NDArray[Any]]:
    """The pure function behind :class:`MapObservation` (an agent calls it on raw env observations)."""
    out: dict[str, NDArray[Any]] = dict(transform_observation(obs, n_sectors))
    m = np.asarray(obs[MAP_KEY], dtype=np.uint8)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ValueError(f"{MAP_KEY} must be a square (N, N) array, got shape {m.shape}")
    out[MAP_KEY] = m[None, :, :].copy()
    return out


class MapFeaturesExtractor(BaseFeaturesExtractor):
    """CNN over ``local_map`` ++ MLP over the vector keys -> ``map_features + vector_features`` features.

    CNN: three strided convolutions (5x5/2, 3x3/2, 3x3/2, ReLU), flatten, linear to ``map_features``. The map
    arrives in [0, 1] (SB3's image scaling) and is shifted by -0.5, so "unknown" (128/255) is ~0 and free and
    occupied have opposite signs. MLP: two ReLU layers of ``vector_features`` over the concatenated vectors."""

    def __init__(
        self,
        observation_space: spaces.Dict,
        channels: Sequence[int] = (16, 32, 32),
        map_features: int = 128,
        vector_features: int = 64,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict) or MAP_KEY not in observation_space.spaces:
            raise ValueError(f"MapFeaturesExtractor needs a Dict space with {MAP_KEY!r}, got {observation_space}")
        keys = [k for k in VECTOR_KEYS if k in observation_space.spaces]
        if "scan" not in keys or "goal" not in keys:
            raise ValueError(
                f"the observation needs 'scan' and 'goal' besides {MAP_KEY!r}; has {sorted(observation_space.spaces)}"
            )
        if len(channels) != 3 or any(int(c) < 1 for c in channels) or map_features < 1 or vector_features < 1:
            raise ValueError(
                "need three channel counts >= 1 and feature sizes >= 1, got "
                f"{channels}, {map_features}, {vector_features}"
            )
        super().__init__(observation_space, features_dim=int(map_features) + int(vector_features))
        shape = _shape(observation_space.spaces[MAP_KEY])
        if len(shape) != 3 or shape[0] != 1 or shape[1] < 16:
            raise ValueError(f"{MAP_KEY} must be (1, N, N) with N >= 16, got {shape}")
        c1, c2, c3 = (int(c) for c in channels)
        self.cnn = nn.Sequential(
            nn.Conv2d(1, c1, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(c1, c2, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flat = int(self.cnn(torch.zeros(1, *shape)).shape[1])
        self.map_head = nn.Sequential(nn.Linear(n_flat, int(map_features)), nn.ReLU())
        self.vector_keys = tuple(keys)
        n_vec = sum(int(np.prod(_shape(observation_space.spaces[k]))) for k in keys)
        self.mlp = nn.Sequential(
            nn.Linear(n_vec, int(vector_features)),
            nn.ReLU(),
            nn.Linear(int(vector_features), int(vector_features)),
            nn.ReLU(),
        )

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        m = observations[MAP_KEY].float()
        if m.dim() == 3:  # (B, N, N): add the channel
            m = m.unsqueeze(1)
        vec = torch.cat([observations[k].float().flatten(1) for k in self.vector_keys], dim=1)
        return torch.cat([self.map_head(self.cnn(m - 0.5)), self.mlp(vec)], dim=1)


def wrap_map_env(env: gym.Env, n_sectors: int = 36, curriculum: Mapping[str, Any] | None = None) -> gym.Env:
    """EKFNav env -> (optional ScenarioCurriculum) -> MapObservation -> actions in [-1, 1]."""
    if curriculum is not None:
        env = ScenarioCurriculum(env, **curriculum)
    ones = np.ones(2, dtype=np.float32)
    return RescaleAction(MapObservation(env, n_sectors=n_sectors), -ones, ones)


def make_map_vec_env(
    env_id: str,
    n_envs: int,
    seed: int,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    n_sectors: int = 36,
    curriculum: Mapping[str, Any] | None = None,
    subproc: bool = True,
    monitor_dir: str | Path | None = None,
) -> VecEnv:
    """``n_envs`` seeded copies (env i seeded ``seed + i``) wrapped by :func:`wrap_map_env`; Monitor files with
    ``is_success`` per episode in ``monitor_dir`` when given."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    kw = dict(env_kwargs or {})
    if int(kw.get("local_map_size", 0)) < 16:
        raise ValueError(f"env_kwargs needs local_map_size >= 16 for the map policy, got {kw.get('local_map_size')}")
    vec_cls = SubprocVecEnv if (subproc and n_envs > 1) else DummyVecEnv
    return make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=kw,
        wrapper_class=wrap_map_env,
        wrapper_kwargs={"n_sectors": n_sectors, "curriculum": curriculum},
        vec_env_cls=vec_cls,
        vec_env_kwargs={"start_method": "spawn"} if vec_cls is SubprocVecEnv else None,
        monitor_dir=None if monitor_dir is None else str(monitor_dir),
        monitor_kwargs={"info_keywords": ("is_success",)},
    )


def _curriculum_kwargs(hp: Mapping[str, Any]) -> tuple[int, dict[str, Any] | None]:
    n_sectors, curriculum = 36, None
    for item in hp.get("env_wrapper", []) or []:
        if not isinstance(item, dict):
            raise ValueError(f"env_wrapper entries must be mappings, got {item!r}")
        for name, kwargs in item.items():
            short = str(name).rsplit(".", 1)[-1]
            if short == "MapObservation":
                n_sectors = int((kwargs or {}).get("n_sectors", 36))
            elif short == "ScenarioCurriculum":
                curriculum = dict(kwargs or {})
            else:
                raise ValueError(f"unknown env_wrapper {name!r}; known: MapObservation, ScenarioCurriculum")
    return n_sectors, curriculum


def build_map_ppo(
    env_id: str = "EKFNavFast-v0",
    *,
    n_envs: int | None = None,
    seed: int = 0,
    hyperparams: str | Path | None = None,
    subproc: bool = True,
    monitor_dir: str | Path | None = None,
    curriculum: bool | Mapping[str, Any] = True,
    device: str = "cpu",
    torch_threads: int | None = 1,
) -> tuple[PPO, VecEnv]:
    """The PPO model and its vectorised env from ``ppo_map.yml`` (``features_extractor_class`` added here,
    since the YAML's python-literal strings cannot name a class). ``curriculum=False`` drops the YAML's
    ScenarioCurriculum (train in the env's own world); a mapping updates its keyword arguments (``seeds``,
    ``weights``). Returns (model, env); the caller closes the env.

    ``torch_threads`` sets torch's intra-op threads for the process (None: leave them). One is the default:
    on the shared 2-core machine (load average ~7-9) two threads made a one-observation ``predict`` 15x
    slower (28/s against 424/s) and a 256-sample update step of the 64 x 64 CNN 3.5x slower (1.01 s against
    0.29 s), since the threads wait on each other behind other processes."""
    if torch_threads is not None:
        if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
            raise ValueError(f"torch_threads must be an integer >= 1 or None, got {torch_threads!r}")
        torch.set_num_threads(torch_threads)
    hp = load_hyperparams("ppo", env_id, hyperparams or PPO_MAP_YAML)
    n = int(n_envs or hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    hp.pop("n_timesteps", None)
    hp.pop("curriculum_stages", None)  # the stage schedule belongs to the trainer (navgym.agents.train)
    n_sectors, cur = _curriculum_kwargs(hp)
    hp.pop("env_wrapper", None)
    env_kwargs = dict(hp.pop("env_kwargs", {}) or {})
    norm = hp.pop("normalize", None)
    policy = hp.pop("policy")
    pk = dict(hp.pop("policy_kwargs", {}) or {})
    pk["features_extractor_class"] = MapFeaturesExtractor
    venv = make_map_vec_env(
        env_id,
        n,
        seed,
        env_kwargs=env_kwargs,
        n_sectors=n_sectors,
        curriculum=None
        if (curriculum is False or cur is None)
        else {**cur, **(curriculum if isinstance(curriculum, Mapping) else {})},
        subproc=subproc,
        monitor_dir=monitor_dir,
    )
    if norm:  # the image stays in [0, 255] for SB3's scaling: normalise only the vector keys
        venv = VecNormalize(venv, **{"norm_obs_keys": list(VECTOR_KEYS), **norm})
    try:
        model = PPO(policy, venv, seed=seed, verbose=0, device=device, policy_kwargs=pk, **hp)
    except Exception:
        venv.close()
        raise
    return model, venv

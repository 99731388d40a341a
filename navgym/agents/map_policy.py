"""A learned baseline that sees the map: a small CNN over the SLAM wrapper's egocentric ``local_map`` plus an
MLP over the scan sectors, the goal and the rest of ``RLObservation``, as an SB3 features extractor (issue 15).

Pieces (torch is imported here, in ``navgym.agents``, with the ``rl`` extra):

* :class:`MapObservation`: EKFNav observation -> ``RLObservation``'s keys + ``local_map`` as a (1, N, N) uint8
  image (SB3 scales image spaces to [0, 1] before the extractor; 128 = never observed becomes ~0.5);
* :class:`MapFeaturesExtractor`: CNN(local_map) ++ MLP(scan, goal, last_action, pose_std) -> features;
* :class:`ScenarioCurriculum`: each reset draws a training-seed episode of the suite (``navgym.scenarios``),
  from ``tb3`` only towards a mix of families over ``ramp_episodes`` resets;
* :func:`make_map_vec_env` / :func:`build_map_ppo`: the vectorised env and the PPO model of ``ppo_map.yml``.

``navgym train --algo ppo-map`` (``navgym.agents.train.train_map_policy``) trains it with the YAML's curriculum
stages; :class:`navgym.agents.map_agent.MapSB3Agent` plays a saved model.
"""

from __future__ import annotations

import logging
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
from navgym.agents.rl_obs import RLObservation, transform_observation
from navgym.agents.sb3 import HYPERPARAMS_DIR, load_hyperparams
from navgym.scenarios import get_scenario

log = logging.getLogger(__name__)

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


class ScenarioCurriculum(gym.Wrapper):
    """Each reset plays a training-seed episode of the suite: its world, start and goal as reset options.

    The share of the ``families`` other than ``base`` grows linearly from 0 to ``p_mix_max`` over
    ``ramp_episodes`` resets (split evenly among them). Seeds are drawn from the first ``pool_seeds`` training
    seeds of each family, and generated episodes are kept (an office floor takes ~1 s to generate and check).
    Held-out seeds (9000 on) are never drawn. Seeded by the first ``reset(seed=...)``."""

    def __init__(
        self,
        env: gym.Env,
        families: Sequence[str] = ("tb3", "clutter", "office"),
        base: str = "tb3",
        p_mix_max: float = 0.6,
        ramp_episodes: int = 200,
        pool_seeds: int = 200,
        seeds: Sequence[int] | None = None,
        weights: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__(env)
        fams = tuple(families)
        if base not in fams:
            raise ValueError(f"base family {base!r} must be one of families {fams}")
        self.scenarios = {f: get_scenario(f) for f in fams}
        bad = [f for f, s in self.scenarios.items() if not s.map_given]
        if not (0.0 <= p_mix_max <= 1.0) or ramp_episodes < 0 or pool_seeds < 1 or bad:
            raise ValueError(
                f"need 0 <= p_mix_max <= 1, ramp_episodes >= 0, pool_seeds >= 1 and map-given families, got "
                f"{p_mix_max}, {ramp_episodes}, {pool_seeds}, map-not-given {bad}"
            )
        self.base, self.p_mix_max, self.ramp_episodes = base, float(p_mix_max), int(ramp_episodes)
        if seeds is None:
            first = max(s.train_seeds.start for s in self.scenarios.values())
            stop = first + min(int(pool_seeds), min(len(s.train_seeds) for s in self.scenarios.values()))
        else:
            first, stop = check_train_seeds(seeds, self.scenarios.values())
        self.seed_range = (int(first), int(stop))
        self.pool_seeds = stop - first
        self.weights: dict[str, float] | None = None
        if weights is not None:
            self.set_weights(weights)
        self.episodes = 0
        self.last_key = ""
        self._max_steps, self._steps, self._return = 0, 0, 0.0
        self._cache: dict[tuple[str, int], Any] = {}
        self._bad: set[tuple[str, int]] = set()  # seeds whose generation failed
        self._rng = np.random.default_rng()

    def set_weights(self, weights: Mapping[str, float]) -> None:
        """Draw families with these relative weights from now on (a curriculum stage), instead of the ramp."""
        w = {str(k): float(v) for k, v in weights.items()}
        unknown = sorted(set(w) - set(self.scenarios))
        if unknown or not w or any(not (np.isfinite(v) and v >= 0) for v in w.values()) or sum(w.values()) <= 0:
            raise ValueError(
                f"weights must map families of {sorted(self.scenarios)} to finite values >= 0 with a positive "
                f"sum, got {weights} (unknown {unknown})"
            )
        self.weights = w

    @property
    def p_mix(self) -> float:
        if self.ramp_episodes == 0:
            return self.p_mix_max
        return self.p_mix_max * min(1.0, self.episodes / self.ramp_episodes)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        fam = self.base
        if self.weights is not None:
            names = list(self.weights)
            p = np.array([self.weights[k] for k in names])
            fam = names[int(self._rng.choice(len(names), p=p / p.sum()))]
        else:
            others = [f for f in self.scenarios if f != self.base]
            if others and self._rng.random() < self.p_mix:
                fam = others[int(self._rng.integers(len(others)))]
        ep = self._draw_episode(fam)
        self.episodes += 1
        self.last_key = ep.key
        self._max_steps, self._steps, self._return = int(ep.settings.max_steps), 0, 0.0
        opts = {"world": ep.world, "start": tuple(ep.start), "goal": tuple(ep.goal), **(options or {})}
        return self.env.reset(seed=seed, options=opts)

    def _draw_episode(self, fam: str, tries: int = 20) -> Any:
        """A cached or newly generated training episode of ``fam``; a seed the generator cannot build (it raises
        RuntimeError after its own retries) is skipped, logged and never drawn again. RuntimeError when
        ``tries`` draws in a row fail."""
        sc = self.scenarios[fam]
        for _ in range(tries):
            s = self.seed_range[0] + int(self._rng.integers(self.pool_seeds))
            if (fam, s) in self._bad:
                continue
            if (fam, s) not in self._cache:
                try:
                    self._cache[(fam, s)] = sc.episode(s, split="train")
                except RuntimeError as e:
                    log.warning("skipping training seed %d of %r: %s", s, fam, e)
                    self._bad.add((fam, s))
                    continue
            return self._cache[(fam, s)]
        raise RuntimeError(f"{tries} draws of {fam!r} training seeds in {self.seed_range} gave no episode")

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """The env's step, truncated at the episode's own budget (``settings.max_steps``: 600 in tb3, 2500 in
        office); the env's TimeLimit must be at least the longest budget (``max_episode_steps``)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        self._return += float(reward)
        if self._max_steps and self._steps >= self._max_steps:
            truncated = True
        if terminated or truncated:  # the episode as the learner saw it (the Monitor inside misses this cut)
            info = {**info, "curriculum_episode": self._episode_record(info)}
        return obs, float(reward), bool(terminated), bool(truncated), info

    def _episode_record(self, info: Mapping[str, Any]) -> dict[str, Any]:
        return {
            "key": self.last_key,
            "family": self.last_key.split("/", 1)[0],
            "return": self._return,
            "length": self._steps,
            "is_success": bool(info.get("is_success", False)),
        }


def check_train_seeds(seeds: Sequence[int], scenarios: Any) -> tuple[int, int]:
    """``(start, stop)`` of a training seed range, checked to lie inside every scenario's training seeds;
    ValueError naming the range and the held-out seeds it must avoid otherwise."""
    if len(seeds) != 2 or any(isinstance(v, bool) or not isinstance(v, int | np.integer) for v in seeds):
        raise ValueError(f"seeds must be two integers (start, stop), got {seeds!r}")
    first, stop = int(seeds[0]), int(seeds[1])
    if stop <= first or first < 0:
        raise ValueError(f"seeds must satisfy 0 <= start < stop, got [{first}, {stop})")
    for sc in scenarios:
        tr, te = sc.train_seeds, sc.test_seeds
        if first < te.stop and te.start < stop:
            raise ValueError(
                f"training seeds [{first}, {stop}) overlap the held-out seeds [{te.start}, {te.stop}) of "
                f"{sc.name!r}; allowed: inside [{tr.start}, {tr.stop})"
            )
        if first < tr.start or stop > tr.stop:
            raise ValueError(f"training seeds [{first}, {stop}) of {sc.name!r} must lie inside [{tr.start}, {tr.stop})")
    return first, stop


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

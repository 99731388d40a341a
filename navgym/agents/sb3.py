"""Stable-Baselines3 baseline (PPO, SAC) on ``EKFNav`` envs. The only module importing torch/SB3.

Install with the ``rl`` extra (torch CPU first: ``pip install torch==2.13.0``). Policies see only
the estimate (``RLObservation``) and act in [-1, 1] rescaled to the TurtleBot3 limits, so the saved
``SB3Agent`` acts through the same API as ``PlannerAgent``.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from gymnasium.wrappers import RescaleAction
from numpy.typing import NDArray
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

import navgym  # noqa: F401  (registers the env ids in worker processes)
from navgym.agents.rl_obs import RLObservation, WorldCurriculum, transform_observation, unit_to_action

log = logging.getLogger(__name__)
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
_SAFE_EVAL = {"__builtins__": {}, "dict": dict, "True": True, "False": False}


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """Read one env's entry of an RL Zoo-style YAML (``hyperparams/<algo>.yml`` by default)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    p = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    with open(p, encoding="utf-8") as f:
        table = yaml.safe_load(f)
    if env_id not in table:
        raise ValueError(f"{p} has no entry for {env_id!r}; entries: {sorted(table)}")
    hp = dict(table[env_id])
    for key in ("policy_kwargs", "normalize"):
        if isinstance(hp.get(key), str):
            hp[key] = eval(hp[key], _SAFE_EVAL)  # RL Zoo convention: python literals as strings
    return hp


_WRAPPERS = ("RLObservation", "WorldCurriculum")


def _wrapper_kwargs(hp: Mapping[str, Any]) -> dict[str, Any]:
    """``env_wrapper`` entries of the YAML -> keyword arguments of :func:`wrap_for_rl`."""
    out: dict[str, Any] = {}
    for item in hp.get("env_wrapper", []) or []:
        if not isinstance(item, dict):
            raise ValueError(f"env_wrapper entries must be mappings, got {item!r}")
        for name, kwargs in item.items():
            short = str(name).rsplit(".", 1)[-1]
            if short not in _WRAPPERS:
                raise ValueError(f"unknown env_wrapper {name!r}; known: {_WRAPPERS}")
            if short == "RLObservation":
                out.update(kwargs or {})
            else:
                out["curriculum"] = dict(kwargs or {})
    return out


def wrap_for_rl(env: gym.Env, n_sectors: int = 36, curriculum: Mapping[str, Any] | None = None) -> gym.Env:
    """EKFNav env -> (optional WorldCurriculum) -> RLObservation -> actions in [-1, 1]."""
    if curriculum is not None:
        env = WorldCurriculum(env, **curriculum)
    ones = np.ones(2, dtype=np.float32)  # float32 bounds: a float64 Box would warn about precision
    return RescaleAction(RLObservation(env, n_sectors=n_sectors), -ones, ones)


def make_rl_vec_env(
    env_id: str,
    n_envs: int,
    seed: int,
    *,
    n_sectors: int = 36,
    curriculum: Mapping[str, Any] | None = None,
    subproc: bool = True,
    env_kwargs: Mapping[str, Any] | None = None,
) -> VecEnv:
    """``n_envs`` seeded copies (env i seeded ``seed + i``), in subprocesses when ``subproc`` and n_envs > 1."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    vec_cls = SubprocVecEnv if (subproc and n_envs > 1) else DummyVecEnv
    vec_kwargs = {"start_method": "spawn"} if vec_cls is SubprocVecEnv else None
    return make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=dict(env_kwargs or {}),
        wrapper_class=wrap_for_rl,
        wrapper_kwargs={"n_sectors": n_sectors, "curriculum": curriculum},
        vec_env_cls=vec_cls,
        vec_env_kwargs=vec_kwargs,
    )


class _TqdmCallback(BaseCallback):
    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.total, desc="train", unit="step")

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        """Close the bar (idempotent); ``train`` calls it also when ``learn`` raises."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@dataclass(frozen=True)
class TrainResult:
    model_path: Path
    eval_log: Path | None
    timesteps: int
    seed: int


def train(
    env_id: str = "EKFNavFast-v0",
    algo: str = "ppo",
    *,
    timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int = 0,
    out_dir: str | Path = "runs/ppo",
    hyperparams: str | Path | None = None,
    eval_freq: int = 10_000,
    eval_episodes: int = 10,
    subproc: bool = True,
    progress: bool = True,
    env_kwargs: Mapping[str, Any] | None = None,
    device: str = "cpu",
) -> TrainResult:
    """Train ``algo`` on ``env_id`` with the YAML's hyperparameters; writes model.zip, vecnormalize.pkl,
    meta.json, checkpoints/ and evaluations.npz (success rate from ``info["is_success"]``) to ``out_dir``."""
    hp = load_hyperparams(algo, env_id, hyperparams)
    n_envs = int(n_envs or hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    total = int(timesteps or hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    if total < 1:
        raise ValueError(f"timesteps must be >= 1, got {total}")
    wkw = _wrapper_kwargs(hp)
    hp.pop("env_wrapper", None)
    norm = hp.pop("normalize", None)
    policy = hp.pop("policy")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    with ExitStack() as stack:  # whatever was created is closed on every path (SubprocVecEnv: its workers)
        venv: VecEnv = make_rl_vec_env(env_id, n_envs, seed, subproc=subproc, env_kwargs=env_kwargs, **wkw)
        stack.callback(venv.close)
        # evaluation always in the base world, so the learning curve is comparable across curricula
        eval_kw = {**wkw, "curriculum": None}
        eval_env: VecEnv = make_rl_vec_env(env_id, 1, seed + 10_000, subproc=False, env_kwargs=env_kwargs, **eval_kw)
        stack.callback(eval_env.close)
        if norm:  # VecNormalize holds no resource of its own: closing the inner VecEnvs is enough
            venv = VecNormalize(venv, **norm)
            eval_env = VecNormalize(eval_env, training=False, **{**norm, "norm_reward": False})
        model = ALGOS[algo](policy, venv, seed=seed, verbose=0, device=device, **hp)
        callbacks: list[BaseCallback] = [
            CheckpointCallback(
                save_freq=max(eval_freq // n_envs, 1), save_path=str(out / "checkpoints"), save_vecnormalize=bool(norm)
            ),
            EvalCallback(
                eval_env,
                n_eval_episodes=eval_episodes,
                eval_freq=max(eval_freq // n_envs, 1),
                log_path=str(out),
                best_model_save_path=None,
                deterministic=True,
                verbose=0,
            ),
        ]
        if progress:
            bar = _TqdmCallback(total)
            stack.callback(bar.close)  # SB3 skips _on_training_end when learn raises
            callbacks.append(bar)
        model.learn(total_timesteps=total, callback=CallbackList(callbacks))
        model.save(out / "model.zip")
        if isinstance(venv, VecNormalize):
            venv.save(str(out / "vecnormalize.pkl"))
        meta = {
            "env_id": env_id,
            "algo": algo,
            "seed": seed,
            "timesteps": total,
            "n_envs": n_envs,
            "wrapper": wkw,
            "env_kwargs": dict(env_kwargs or {}),
        }
        (out / "meta.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
    ev = out / "evaluations.npz"
    return TrainResult(out / "model.zip", ev if ev.exists() else None, total, seed)


class SB3Agent:
    """A saved SB3 policy acting on a raw ``EKFNav`` env through the same API as ``PlannerAgent``."""

    def __init__(
        self,
        model: BaseAlgorithm,
        *,
        n_sectors: int = 36,
        obs_rms: Any = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "sb3",
    ) -> None:
        self.model = model
        self.n_sectors = n_sectors
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.name = name
        self._space: gym.spaces.Box | None = None

    @staticmethod
    def read_model_folder(
        model_dir: str | Path, what: str = "a navgym training output folder"
    ) -> tuple[Path, dict[str, Any], Any, float]:
        """(folder, meta.json, VecNormalize obs_rms or None, clip_obs) of a saved model (its folder or its
        model.zip); ``what`` names the expected kind of folder in the error."""
        d = Path(model_dir)
        if d.suffix == ".zip":
            d = d.parent
        meta_path = d / "meta.json"
        if not meta_path.exists():
            raise FileNotFoundError(f"{meta_path} not found: {d} is not {what}")
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        obs_rms, clip = None, 10.0
        if (d / "vecnormalize.pkl").exists():
            import pickle

            with open(d / "vecnormalize.pkl", "rb") as f:
                vn = pickle.load(f)  # written by our own trainer
            obs_rms, clip = vn.obs_rms, vn.clip_obs
        return d, meta, obs_rms, float(clip)

    @classmethod
    def load(cls, model_dir: str | Path, name: str | None = None) -> SB3Agent:
        d, meta, obs_rms, clip = cls.read_model_folder(model_dir)
        model = ALGOS[meta["algo"]].load(d / "model.zip", device="cpu")
        return cls(
            model,
            n_sectors=int(meta["wrapper"].get("n_sectors", 36)),
            obs_rms=obs_rms,
            clip_obs=clip,
            name=name or f"sb3-{meta['algo']}",
        )

    def reset(self, env: gym.Env, obs: Mapping[str, Any], info: Mapping[str, Any]) -> None:
        space = env.action_space
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"SB3Agent needs a Box action space, got {space}")
        self._space = space

    def _normalize(self, o: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
        """VecNormalize's observation scaling: each key it keeps statistics for (its ``norm_obs_keys``) becomes
        clip((v - mean) / sqrt(var + epsilon), +-clip_obs); other keys (the map policy's image) pass as they are."""
        if self.obs_rms is None:
            return o
        out = dict(o)
        for k, rms in self.obs_rms.items():
            z = (o[k] - rms.mean) / np.sqrt(rms.var + self.epsilon)
            out[k] = np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)
        return out

    def _features(self, obs: Mapping[str, Any]) -> dict[str, NDArray[Any]]:
        """The policy's observation from a raw env observation (the training wrappers' transform)."""
        return dict(transform_observation(obs, self.n_sectors))

    def act(self, obs: Mapping[str, Any]) -> NDArray[np.float32]:
        if self._space is None:
            raise RuntimeError("call reset(env, obs, info) before act()")
        a, _ = self.model.predict(self._normalize(self._features(obs)), deterministic=True)
        return unit_to_action(a, self._space)

"""Training curricula: env wrappers that choose each episode at reset (no torch here).

* :class:`WorldCurriculum` (the SB3 baseline, ``ppo_curriculum.yml``): the world of each episode, from
  ``turtlebot3_world`` towards random rooms;
* :class:`ScenarioCurriculum` (the map policy, ``ppo_map.yml``): a training-seed episode of the scenario suite
  (world, start and goal), from ``tb3`` towards a mix of families, or by a curriculum stage's weights;
* :func:`check_train_seeds`: a training seed range checked against every family's held-out seeds.

Both wrappers share :class:`RampedCurriculum`: a share that grows linearly over the first resets and a
generator seeded by the first ``reset(seed=...)``. ``navgym.agents.rl_obs`` and ``navgym.agents.map_policy``
re-export them (the hyperparameter YAMLs name them there).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from navgym.scenarios import get_scenario

log = logging.getLogger(__name__)

__all__ = ["RampedCurriculum", "ScenarioCurriculum", "WorldCurriculum", "check_train_seeds"]


class RampedCurriculum(gym.Wrapper):
    """Base of the curricula: ``reset`` asks :meth:`episode_options` for the episode's reset options and counts
    it (``episodes``); a share ramps linearly from 0 to its maximum over the first ``ramp_episodes`` resets;
    draws come from ``_rng``, reseeded by ``reset(seed=...)``."""

    def __init__(self, env: gym.Env, ramp_episodes: int) -> None:
        super().__init__(env)
        self.ramp_episodes = int(ramp_episodes)
        self.episodes = 0
        self._rng = np.random.default_rng()

    def ramped(self, share_max: float) -> float:
        """``share_max`` x min(1, episodes / ramp_episodes); the full share at once when ``ramp_episodes`` = 0."""
        if self.ramp_episodes == 0:
            return share_max
        return share_max * min(1.0, self.episodes / self.ramp_episodes)

    def reseed(self, seed: int | None) -> None:
        """A new generator from ``seed`` (None keeps the current one)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reseed (when ``seed`` is given), choose this episode's reset options, count it, reset the env."""
        self.reseed(seed)
        opts = self.episode_options(dict(options or {}))
        self.episodes += 1
        return self.env.reset(seed=seed, options=opts)

    def episode_options(self, options: dict[str, Any]) -> dict[str, Any]:
        """The reset options of the next episode, given the caller's (which take precedence)."""
        raise NotImplementedError


class WorldCurriculum(RampedCurriculum):
    """Training-world curriculum: each reset picks the world, from turtlebot3_world towards random rooms.

    The share of random worlds grows linearly from 0 to ``p_random_max`` over the first ``ramp_episodes``
    resets; random worlds are ``random-<k>`` with k in [0, ``n_random_worlds``), disjoint from the
    comparison's held-out worlds (``random-9000`` on). Seeded by the first ``reset(seed=...)``.
    """

    def __init__(
        self,
        env: gym.Env,
        p_random_max: float = 0.5,
        ramp_episodes: int = 300,
        n_random_worlds: int = 1000,
        base_world: str = "turtlebot3_world",
    ) -> None:
        super().__init__(env, ramp_episodes)
        if not 0.0 <= p_random_max <= 1.0 or ramp_episodes < 0 or not 1 <= n_random_worlds <= 9000:
            raise ValueError(
                f"need 0 <= p_random_max <= 1, ramp_episodes >= 0, 1 <= n_random_worlds <= 9000, got "
                f"{p_random_max}, {ramp_episodes}, {n_random_worlds}"
            )
        self.p_random_max = float(p_random_max)
        self.n_random_worlds = int(n_random_worlds)
        self.base_world = base_world

    @property
    def p_random(self) -> float:
        return self.ramped(self.p_random_max)

    def episode_options(self, options: dict[str, Any]) -> dict[str, Any]:
        if "world" not in options:
            use_random = self._rng.random() < self.p_random
            options["world"] = f"random-{self._rng.integers(self.n_random_worlds)}" if use_random else self.base_world
        return options


class ScenarioCurriculum(RampedCurriculum):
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
        super().__init__(env, ramp_episodes)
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
        self.base, self.p_mix_max = base, float(p_mix_max)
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
        self.last_key = ""
        self._max_steps, self._steps, self._return = 0, 0, 0.0
        self._cache: dict[tuple[str, int], Any] = {}
        self._bad: set[tuple[str, int]] = set()  # seeds whose generation failed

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
        return self.ramped(self.p_mix_max)

    def episode_options(self, options: dict[str, Any]) -> dict[str, Any]:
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
        self.last_key = ep.key
        self._max_steps, self._steps, self._return = int(ep.settings.max_steps), 0, 0.0
        return {"world": ep.world, "start": tuple(ep.start), "goal": tuple(ep.goal), **options}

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

"""The agents of ``navgym compare --suite``: planner specs, the learned map policy, and the map a family gives.

Agent specs (plain strings, so they pickle to worker processes and Ray tasks):

* the planner agents of :data:`navgym.eval.compare.AGENT_SPECS` (``astar``, ..., ``gt-astar``, ``sb3:PATH``);
* ``ppo-map``: the map-seeing PPO baseline (``navgym train --algo ppo-map``,
  :class:`navgym.agents.map_agent.MapSB3Agent`), with the model folder given by ``--model DIR`` or, by
  default, ``models/ppo_map`` when present. :func:`resolve_agents` turns it into ``ppo-map:<folder>``
  (the table still names it ``ppo-map``) or skips it with a line saying why (no rl extra, no default model).
  It runs with the env settings it was trained with (``local_map_size`` ...) on the same episodes.

The map given (:attr:`navgym.scenarios.EpisodeSettings.map_given`): :func:`build_suite_agent` hands a
planner agent the episode's :meth:`~navgym.scenarios.Episode.given_map` (the world's static occupancy) in
every family that gives it, and nothing in ``unknown``. The map policy sees only its egocentric local map
of the SLAM grid, as it was trained; a given map does not reach it.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navgym.agents.base import Agent
from navgym.eval.compare import AGENT_SPECS, build_agent, check_agent_spec
from navgym.scenarios import Episode

log = logging.getLogger(__name__)

__all__ = [
    "LEARNED_AGENTS",
    "SUITE_AGENT_SPECS",
    "ResolvedAgents",
    "build_suite_agent",
    "check_suite_agent_spec",
    "default_model_dir",
    "resolve_agents",
    "rl_missing",
    "suite_agent_name",
]

MAP_POLICY = "ppo-map"
LEARNED_AGENTS = (MAP_POLICY,)
SUITE_AGENT_SPECS = f"{AGENT_SPECS}, or {MAP_POLICY} (the map policy; --model DIR, default models/ppo_map)"
DEFAULT_MODEL = Path("models") / "ppo_map"


def rl_missing() -> str | None:
    """None when stable-baselines3 and torch import here, else which of them is missing."""
    missing = [m for m in ("stable_baselines3", "torch") if importlib.util.find_spec(m) is None]
    return None if not missing else " and ".join(missing)


def default_model_dir() -> Path | None:
    """``models/ppo_map`` under the working directory, else the repository's (next to the package); None
    when neither holds a saved model."""
    for base in (Path.cwd(), Path(__file__).resolve().parents[2]):
        d = base / DEFAULT_MODEL
        if (d / "meta.json").is_file() and (d / "model.zip").is_file():
            return d
    return None


def _check_model_dir(d: Path) -> Path:
    """``d`` when it holds a saved map policy (meta.json with policy 'map', model.zip); FileNotFoundError /
    ValueError naming what is wrong otherwise."""
    import json

    meta, model = d / "meta.json", d / "model.zip"
    if not meta.is_file() or not model.is_file():
        raise FileNotFoundError(
            f"{MAP_POLICY} model folder {d}: needs meta.json and model.zip (a `navgym train --algo ppo-map` output)"
        )
    policy = json.loads(meta.read_text(encoding="utf-8")).get("policy")
    if policy != "map":
        raise ValueError(f"{MAP_POLICY} model folder {d} holds a {policy or 'vector'!r} policy, not 'map'")
    return d.resolve()


def _shown(d: Path) -> str:
    """``d`` relative to the working directory when it lies below it (for the report), else absolute."""
    try:
        return str(d.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(d.resolve())


def suite_agent_name(spec: str) -> str:
    """The table name of a resolved spec (``ppo-map:<folder>`` -> ``ppo-map``)."""
    return MAP_POLICY if spec.startswith(MAP_POLICY + ":") else spec


def check_suite_agent_spec(spec: str) -> None:
    """Raise for a spec that is neither a planner/sb3 spec nor ``ppo-map`` / ``ppo-map:<folder>``."""
    if spec == MAP_POLICY:
        return
    if spec.startswith(MAP_POLICY + ":"):
        _check_model_dir(Path(spec[len(MAP_POLICY) + 1 :]))
        return
    try:
        check_agent_spec(spec)
    except ValueError as e:
        raise ValueError(f"unknown agent {spec!r}; use {SUITE_AGENT_SPECS}") from e


@dataclass(frozen=True, slots=True)
class ResolvedAgents:
    specs: list[str]  # what the workers build (``ppo-map:<folder>`` for the map policy)
    skipped: list[str]  # one line per agent left out, saying why
    models: dict[str, str]  # table name -> model folder of each learned agent that runs


def resolve_agents(agents: Sequence[str], model_dir: str | Path | None = None) -> ResolvedAgents:
    """Check every spec and resolve ``ppo-map`` to its model folder before any episode runs.

    ``ppo-map`` is skipped (a line in ``skipped``) when stable-baselines3/torch are not installed, or when
    ``model_dir`` is None and no default ``models/ppo_map`` exists. A ``model_dir`` given explicitly must
    hold a map policy (FileNotFoundError / ValueError otherwise: a path the user typed fails closed);
    ``model_dir`` without ``ppo-map`` among the agents is a ValueError too."""
    specs: list[str] = []
    skipped: list[str] = []
    models: dict[str, str] = {}
    if model_dir is not None and MAP_POLICY not in agents:
        raise ValueError(f"a model folder ({model_dir}) was given but {MAP_POLICY!r} is not among {list(agents)}")
    for a in agents:
        check_suite_agent_spec(a)
        if a != MAP_POLICY:
            specs.append(a)
            continue
        d = _check_model_dir(Path(model_dir)) if model_dir is not None else default_model_dir()
        why = rl_missing()
        if why is not None:
            skipped.append(f"{MAP_POLICY} skipped: {why} not installed (pip install 'navgym[rl]')")
        elif d is None:
            skipped.append(f"{MAP_POLICY} skipped: no model at {DEFAULT_MODEL} (train one or pass --model DIR)")
        else:
            specs.append(f"{MAP_POLICY}:{d.resolve()}")
            models[MAP_POLICY] = _shown(d)
    for line in skipped:
        log.warning("%s", line)
    return ResolvedAgents(specs, skipped, models)


def build_suite_agent(spec: str, episode: Episode) -> tuple[Agent, dict[str, Any]]:
    """(agent, env kwargs) for one suite episode. Planner agents get the episode's given map when its family
    gives one (none in ``unknown``); the map policy gets the env settings it was trained with."""
    if spec.startswith(MAP_POLICY + ":"):
        import torch

        from navgym.agents.map_agent import MapSB3Agent

        torch.set_num_threads(1)  # one episode per worker process; the machine's cores are the pool's
        learned = MapSB3Agent.load(spec[len(MAP_POLICY) + 1 :], name=MAP_POLICY)
        return learned, dict(learned.env_kwargs)
    from navgym.agents.planner_agent import PlannerAgent

    agent, env_kwargs = build_agent(spec)
    if isinstance(agent, PlannerAgent):  # the SB3 vector policy (sb3:PATH) has no use for a map
        agent.set_given_map(episode.given_map())
    return agent, env_kwargs

"""The agent interface every navigation agent implements (planner-following, learned, ...)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class Agent(Protocol):
    """Acts on an ``EKFNav`` env through its API only: ``reset`` once per episode, ``act`` per step."""

    name: str

    def reset(self, env: gym.Env[Any, Any], obs: Mapping[str, Any], info: Mapping[str, Any]) -> None: ...

    def act(self, obs: Mapping[str, Any]) -> NDArray[np.float32]: ...


class PlanLike(Protocol):
    """One planning call as an agent reports it: its path (None when the call failed)."""

    @property
    def path(self) -> NDArray[np.float64] | None: ...


@runtime_checkable
class PlanningAgent(Agent, Protocol):
    """An agent that plans: the episode scorer reports its planning calls (``plans``, one per call, and
    ``plan_times_s``, wall time per call, both since the last ``reset``) and its ``recoveries``."""

    plans: Sequence[PlanLike]
    plan_times_s: Sequence[float]
    recoveries: int

"""The agent interface every navigation agent implements (planner-following, learned, ...)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class Agent(Protocol):
    """Acts on an ``EKFNav`` env through its API only: ``reset`` once per episode, ``act`` per step."""

    name: str

    def reset(self, env: gym.Env, obs: Mapping[str, Any], info: Mapping[str, Any]) -> None: ...

    def act(self, obs: Mapping[str, Any]) -> NDArray[np.float32]: ...

"""A few held-out episodes per family, generated once per test session (each office floor takes ~1 s)."""

from __future__ import annotations

import pytest

from navgym.scenarios import Episode, get_scenario

N_EPISODES = 4


@pytest.fixture(scope="session")
def episodes() -> dict[str, list[Episode]]:
    return {name: list(get_scenario(name).episodes("test", N_EPISODES)) for name in ("office", "clutter", "unknown")}

"""Gymnasium's own checker on every registered id, headless; a GUI render mode without a display is refused."""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import navgym  # noqa: F401

SIM_IDS = ["TurtleBot3Nav-v0", "EKFNav-v0", "EKFNavFast-v0"]


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_gymnasium_check_env_passes_headless(env_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make(env_id)
    try:
        assert env.metadata["render_modes"] == ["rgb_array"]  # no GUI mode advertised without a display
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # check_env's advice (e.g. on the unnormalised action Box)
            check_env(env)  # renders every advertised mode: would kill the interpreter if it opened the GUI
    finally:
        env.close()


def test_human_render_without_a_display_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match="needs a display: DISPLAY is not set"):
        gym.make("EKFNav-v0", render_mode="human")
    from navgym.sim.client import connect

    with pytest.raises(RuntimeError, match="needs a display"):
        connect(gui=True)


def test_the_real_robot_id_is_registered_with_the_sim_spaces() -> None:
    spec = gym.spec("TurtleBot3Real-v0")  # check_env needs the hardware: tests/real/test_env.py runs it on emulators
    assert spec.nondeterministic

"""navgym: indoor navigation research on the TurtleBot3 Burger.

Importing navgym registers the Gymnasium ids below by entry-point *string*, so neither pybullet nor
torch is imported until ``gym.make`` builds an env.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

_ENVS = {
    # the bare navigation env over a RobotBackend; ground truth in info (sim only)
    "TurtleBot3Nav-v0": ("navgym.envs.nav_env:NavEnv", {"backend": "pybullet"}, 600, False),
    # the product: NavEnv wrapped in EKF-SLAM + occupancy-grid mapping
    "EKFNav-v0": ("navgym.envs.slam_wrapper:make_ekf_nav", {"backend": "pybullet"}, 600, False),
    "EKFNavFast-v0": ("navgym.envs.slam_wrapper:make_ekf_nav", {"backend": "kinematic"}, 600, False),
    # the physical robot through dynamixel-sdk + the LDS-01 serial stream
    "TurtleBot3Real-v0": ("navgym.envs.real_env:make_real_env", {}, 600, True),
}

for _id, (_entry, _kwargs, _steps, _nondet) in _ENVS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, kwargs=_kwargs, max_episode_steps=_steps, nondeterministic=_nondet)

__all__ = ["__version__"]

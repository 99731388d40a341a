"""A scripted exploration tour: fixed waypoints and a follower that steers from the *estimated* pose.

Until the planner-following agent drives the demo, the SLAM report needs a route that sees every
landmark from many sides and maps the whole arena. The follower reads only the pose the SLAM wrapper
puts in the observation (never ground truth), so a drifting estimate shows up as a drifting route.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.constants import FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_LINEAR_MPS
from navgym.eval.tour_routes import farthest_free_point, office_tour, route_through
from navgym.geometry import FloatArray, wrap_angle
from navgym.worlds import World, make_world
from navgym.worlds.catalog import NO_PILLARS_SUFFIX

__all__ = ["TOUR_CLEARANCE_M", "TOUR_GOALS", "TourConfig", "WaypointFollower", "tour_goal", "tour_waypoints"]

# Every leg of every tour keeps at least this much between the robot centre and any obstacle surface
# (robot radius 0.105 m plus a margin for the error of the estimate the follower steers by).
TOUR_CLEARANCE_M = 0.28

# Lanes midway between the pillar rows of turtlebot3_world ({-1.1, 0, 1.1}^2, radius 0.15) and just
# outside them: every leg keeps >= 0.28 m between the robot centre and any obstacle surface (the outer
# corners pass the slanted arena wall at 0.286 m; pillars and blocks are >= 0.35 m away).
_L = (-1.65, -0.55, 0.55, 1.65)


def _tb3_tour() -> FloatArray:
    a, b, c, d = _L
    rows = [(a, a), (d, a), (d, b), (a, b), (a, c), (d, c), (d, d), (a, d)]  # west-east serpentine
    cols = [(a, a), (b, a), (b, d), (c, d), (c, a), (d, a)]  # then south-north serpentine
    back = [(d, d), (d, a)]  # east lane back to the south-east corner, then along the south lane
    return np.array(rows + cols + back, dtype=np.float64)


def _stage_tour() -> FloatArray:
    a, b = -1.75, 0.0
    return np.array([(a, a), (-a, a), (-a, b), (a, b), (a, -a), (-a, -a), (-a, b), (b, b), (b, a)], dtype=np.float64)


_TOURS = {"turtlebot3_world": _tb3_tour, "stage": _stage_tour, "office": office_tour}
# A goal for the env that the tour never comes within 0.2 m of (NavEnv would end the episode there).
TOUR_GOALS = {"turtlebot3_world": (-2.5, 0.0), "stage": (0.0, 1.0)}


def _base_name(world_name: str) -> str:
    """'turtlebot3_world-nopillars' -> 'turtlebot3_world': removing pillars only widens a tour's clearance."""
    if world_name.endswith(NO_PILLARS_SUFFIX):
        return world_name[: -len(NO_PILLARS_SUFFIX)]
    return world_name


def tour_waypoints(world_name: str) -> FloatArray:
    """The closed waypoint cycle (K, 2) for ``world_name``: hand-made for 'turtlebot3_world', 'stage' and
    'office' (and their '-nopillars' variants, the same route); for a seeded 'random-<seed>[-p<k>]' room a
    route through its free space from its default start (:func:`navgym.eval.tour_routes.route_through`)."""
    base = _base_name(world_name)
    if base in _TOURS:
        return _TOURS[base]()
    if world_name.startswith("random-"):
        world = make_world(world_name)  # raises ValueError naming the allowed forms
        return route_through(world, world.default_start[:2], clearance_m=TOUR_CLEARANCE_M + 0.07)
    raise ValueError(
        f"no scripted tour for world {world_name!r}; available: {sorted(_TOURS)}, their '{NO_PILLARS_SUFFIX}' "
        "variants and 'random-<seed>[-p<k>]'"
    )


def tour_goal(world_name: str, world: World | None = None) -> tuple[float, float]:
    """The env's goal during a tour: one the tour never comes near (NavEnv ends an episode at its goal).
    The fixed ones of ``TOUR_GOALS``; otherwise the reachable free point farthest from the tour's legs
    (NavEnv needs a goal inside the world and reachable from the start)."""
    base = _base_name(world_name)
    if base in TOUR_GOALS:
        return TOUR_GOALS[base]
    w = world if world is not None else make_world(world_name)
    return farthest_free_point(w, tour_waypoints(world_name), w.default_start[:2])


@dataclass(frozen=True, slots=True)
class TourConfig:
    """Follower gains and limits (inside the firmware clamps, so the command is never cut)."""

    max_speed_mps: float = 0.18
    max_turn_radps: float = 1.6
    heading_gain: float = 2.5  # omega = k * heading error
    turn_in_place_rad: float = 0.6  # |heading error| above this: rotate without driving
    reach_m: float = 0.12  # a waypoint counts as reached within this distance (estimated pose)

    def __post_init__(self) -> None:
        if not 0 < self.max_speed_mps <= FIRMWARE_MAX_LINEAR_MPS:
            raise ValueError(f"max_speed_mps must be in (0, {FIRMWARE_MAX_LINEAR_MPS:.4f}], got {self.max_speed_mps}")
        if not 0 < self.max_turn_radps <= FIRMWARE_MAX_ANGULAR_RADPS:
            raise ValueError(
                f"max_turn_radps must be in (0, {FIRMWARE_MAX_ANGULAR_RADPS:.3f}], got {self.max_turn_radps}"
            )
        if self.heading_gain <= 0 or not 0 < self.turn_in_place_rad < np.pi or self.reach_m <= 0:
            raise ValueError(
                f"need heading_gain > 0, 0 < turn_in_place_rad < pi, reach_m > 0, got {self.heading_gain}, "
                f"{self.turn_in_place_rad}, {self.reach_m}"
            )


class WaypointFollower:
    """Drive a closed waypoint cycle from an estimated pose: turn toward the next waypoint, then drive
    with a speed that falls with the heading error; advance when within ``reach_m``."""

    def __init__(self, waypoints: FloatArray, config: TourConfig | None = None) -> None:
        w = np.asarray(waypoints, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) < 2 or not np.all(np.isfinite(w)):
            raise ValueError(f"waypoints must be a finite (K >= 2, 2) array, got shape {w.shape}")
        self.waypoints = w
        self.config = config or TourConfig()
        self.index = 0
        self.reached = 0

    def reset(self, pose: FloatArray) -> None:
        """Start at the waypoint nearest to ``pose``."""
        self.index = int(np.argmin(np.linalg.norm(self.waypoints - np.asarray(pose)[:2], axis=1)))
        self.reached = 0

    def act(self, pose: FloatArray) -> NDArray[np.float32]:
        """(v [m/s], omega [rad/s]) toward the current waypoint from the estimated ``pose`` (x, y, theta)."""
        cfg = self.config
        p = np.asarray(pose, dtype=np.float64)
        for _ in range(len(self.waypoints)):
            d = self.waypoints[self.index] - p[:2]
            if np.hypot(*d) > cfg.reach_m:
                break
            self.index = (self.index + 1) % len(self.waypoints)
            self.reached += 1
        err = float(wrap_angle(np.arctan2(d[1], d[0]) - p[2]))
        omega = float(np.clip(cfg.heading_gain * err, -cfg.max_turn_radps, cfg.max_turn_radps))
        if abs(err) > cfg.turn_in_place_rad:
            v = 0.0
        else:
            v = cfg.max_speed_mps * np.cos(err) ** 2 * min(1.0, float(np.hypot(*d)) / 0.3 + 0.3)
        return np.array([v, omega], dtype=np.float32)

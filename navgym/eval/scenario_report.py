"""``navgym scenarios``: the suite's families as a table, and one episode described or drawn headless."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from navgym.scenarios import Episode, describe, get_scenario

__all__ = ["describe_episode", "render_scenario", "scenarios_table"]

_COLUMNS = (
    ("name", "family"),
    ("version", "version"),
    ("world_size", "world (W x H)"),
    ("train_seeds", "train seeds"),
    ("test_seeds", "held-out seeds"),
    ("max_steps", "max steps (5 Hz)"),
    ("sensing", "sensing"),
    ("map_given", "map given"),
    ("goal_tolerance_m", "goal radius [m]"),
    ("description", "worlds"),
)


def scenarios_table() -> str:
    """Every family with its version, world size, seed ranges and episode settings, as markdown."""
    rows = describe()
    out = "| " + " | ".join(h for _, h in _COLUMNS) + " |\n|" + "---|" * len(_COLUMNS) + "\n"
    for r in rows:
        out += "| " + " | ".join(str(r[k]) for k, _ in _COLUMNS) + " |\n"
    return out


def _split_of(family: str, seed: int) -> str:
    sc = get_scenario(family)
    return "held-out" if seed in sc.test_seeds else "train" if seed in sc.train_seeds else "outside both ranges"


def describe_episode(ep: Episode) -> str:
    """One line per fact of an episode: key, split, world and size, start, goal, shortest path, settings."""
    xmin, ymin, xmax, ymax = ep.world.bounds
    peds = ep.extras.get("pedestrians", ())
    lines = [
        f"{ep.key} ({_split_of(ep.scenario, ep.seed)} seed)",
        f"world {ep.world.name}: {xmax - xmin:.2f} x {ymax - ymin:.2f} m (bounds), {len(ep.world.polygons)} "
        f"polygons, {len(ep.world.cylinders)} cylinders" + (f", {len(peds)} pedestrians" if peds else ""),
        f"start ({ep.start[0]:.2f}, {ep.start[1]:.2f}, {ep.start[2]:.2f} rad) -> goal ({ep.goal[0]:.2f}, "
        f"{ep.goal[1]:.2f}); shortest path {ep.path_length_m:.2f} m",
        f"max_steps {ep.settings.max_steps}, sensing {ep.settings.sensing}, map given {ep.settings.map_given}, "
        f"goal radius {ep.settings.goal_tolerance_m} m",
    ]
    return "\n".join(lines)


def render_scenario(family: str, seed: int, png: str | Path | None = None) -> str:
    """The episode of ``family`` at ``seed`` described (and drawn into ``png`` when given: world, start,
    goal, people at t = 0 on their loops); returns the description. ValueError for an unknown family or a
    negative seed."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    ep = get_scenario(family).episode(seed)
    text = describe_episode(ep)
    if png is None:
        return text
    from navgym.eval.plots import plot_scenario
    from navgym.scenarios import positions_at

    peds = list(ep.extras.get("pedestrians", ()))
    xy = positions_at(peds, 0.0) if peds else None
    path = plot_scenario(
        png,
        ep.world,
        ep.start,
        ep.goal,
        goal_tolerance_m=ep.settings.goal_tolerance_m,
        title=f"{ep.key}: shortest path {ep.path_length_m:.1f} m",
        pedestrian_xy=xy,
        pedestrian_radius_m=np.array([p.radius_m for p in peds]) if peds else None,
        pedestrian_loops=[p.waypoints for p in peds],
    )
    return f"{text}\npng: {path}"

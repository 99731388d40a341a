"""Planner comparison (design document section 7.3): A*, Dijkstra and RRT on the turtlebot3_world map
(or a SLAM map from a map_server YAML) and on seeded random obstacle maps at 10/15/20% density.

Protocol (as Nav2's planner benchmark): a fixed seed draws start-goal pairs in one free component of the
inflated costmap; every planner plans every pair; per map and planner we report success rate, path
length (mean, and mean ratio to the A* path length on the pairs both solved), planning time (median,
p95) and nodes expanded. :func:`compare` backs ``navgym planners``; ``make bench`` calls the library parts.
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from tqdm import tqdm

from navgym.planners import AStarPlanner, DijkstraPlanner, Planner, PlanningError, RRTPlanner, path_length
from navgym.planners.costmap import CostmapConfig, build_costmap, costmap_from_grid
from navgym.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]
DENSITIES = (0.10, 0.15, 0.20)


def random_obstacle_grid(
    rng: np.random.Generator,
    density: float,
    shape: tuple[int, int] = (100, 100),
    resolution_m: float = 0.05,
    block_cells: tuple[int, int] = (2, 8),
) -> OccupancyGrid:
    """Square/rectangular blocks (sides uniform in ``block_cells``) dropped until ``density`` of the cells
    are occupied (100); the rest is free (0)."""
    if not 0.0 <= density < 1.0:
        raise ValueError(f"density must be in [0, 1), got {density}")
    h, w = shape
    occ = np.zeros(shape, dtype=bool)
    while occ.mean() < density:
        bh, bw = rng.integers(block_cells[0], block_cells[1] + 1, size=2)
        r, c = rng.integers(0, h - bh + 1), rng.integers(0, w - bw + 1)
        occ[r : r + bh, c : c + bw] = True
    return OccupancyGrid.from_array(np.where(occ, 100, 0), resolution_m)


def turtlebot3_grid(resolution_m: float = 0.05) -> OccupancyGrid:
    """Ground-truth raster of turtlebot3_world as an OccupancyGrid (100 occupied, 0 free)."""
    from navgym.worlds import make_world  # pure data, no pybullet

    occ, origin = make_world("turtlebot3_world").raster(resolution_m)
    return OccupancyGrid.from_array(np.where(occ, 100, 0), resolution_m, origin)


def sample_pairs(
    grid: OccupancyGrid,
    rng: np.random.Generator,
    n: int,
    *,
    min_distance_m: float = 1.0,
    anchor_xy: Sequence[float] | None = None,
    config: CostmapConfig | None = None,
) -> list[tuple[FloatArray, FloatArray]]:
    """``n`` (start, goal) points, uniform inside free cells of one 4-connected free component of the
    inflated costmap (the one holding ``anchor_xy``, else the largest), at least ``min_distance_m`` apart."""
    cm = costmap_from_grid(grid, config)
    labels, k = ndimage.label(cm.free)
    if k == 0:
        raise ValueError("the map has no free cell")
    if anchor_xy is not None:
        r, c = cm.world_to_cell(np.asarray(anchor_xy, dtype=np.float64)[:2])
        lab = int(labels[r, c]) if cm.in_bounds(np.array([r, c])) else 0
        if lab == 0:
            raise ValueError(f"anchor {tuple(anchor_xy)} is not in free space")
    else:
        lab = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    cells = np.argwhere(labels == lab)
    pairs: list[tuple[FloatArray, FloatArray]] = []
    for _ in range(1000 * n):
        if len(pairs) == n:
            break
        s, g = (
            cm.cell_to_world(cells[rng.integers(len(cells))]) + (rng.random(2) - 0.5) * cm.resolution_m for _ in "sg"
        )
        if np.hypot(*(g - s)) >= min_distance_m:
            pairs.append((s, g))
    if len(pairs) < n:
        raise ValueError(f"could only sample {len(pairs)} of {n} pairs {min_distance_m} m apart")
    return pairs


@dataclass(frozen=True, slots=True)
class Trial:
    map_name: str
    map_index: int
    pair_index: int
    planner: str
    success: bool
    error: str
    length_m: float
    time_s: float
    expanded: int


def default_planners(seed: int = 0) -> dict[str, Planner]:
    return {"A*": AStarPlanner(), "Dijkstra": DijkstraPlanner(), "RRT": RRTPlanner(seed=seed)}


def run_trials(
    maps: Mapping[str, Sequence[tuple[OccupancyGrid, Sequence[tuple[FloatArray, FloatArray]]]]],
    planners: Mapping[str, Planner],
    *,
    progress: bool = True,
) -> list[Trial]:
    """Every planner on every (grid, pairs) of every map family (numba kernels warmed up first, and each
    grid's costmap built before its timed calls, so times are planning only)."""
    tiny = build_costmap(np.zeros((4, 4), dtype=np.int8), 0.05, config=CostmapConfig(inflation_radius_m=0.0))
    for planner in planners.values():
        try:
            planner.plan(tiny, (0.01, 0.01), (0.19, 0.19))
        except PlanningError:
            pass
    total = sum(len(p) for items in maps.values() for _, p in items) * len(planners)
    out: list[Trial] = []
    with tqdm(total=total, desc="planners", disable=not progress, leave=False) as bar:
        for name, items in maps.items():
            for mi, (grid, pairs) in enumerate(items):
                for planner in planners.values():  # build the cached costmap outside the timed calls
                    if hasattr(planner, "costmap"):
                        planner.costmap(grid)
                for pi, (s, g) in enumerate(pairs):
                    for pname, planner in planners.items():
                        try:
                            res = planner.plan(grid, s, g)
                            t = Trial(name, mi, pi, pname, True, "", path_length(res.path), res.time_s, res.expanded)
                        except PlanningError as e:
                            t = Trial(name, mi, pi, pname, False, type(e).__name__, math.nan, math.nan, 0)
                        out.append(t)
                        bar.update()
    return out


def summarize(trials: Sequence[Trial], reference: str = "A*") -> list[dict[str, Any]]:
    """One row per (map, planner): success rate, mean length, mean length / reference, time median/p95."""
    ref = {(t.map_name, t.map_index, t.pair_index): t.length_m for t in trials if t.planner == reference and t.success}
    rows: list[dict[str, Any]] = []
    keys = list(dict.fromkeys((t.map_name, t.planner) for t in trials))
    for map_name, planner in keys:
        ts = [t for t in trials if t.map_name == map_name and t.planner == planner]
        ok = [t for t in ts if t.success]
        ratios = [
            t.length_m / ref[(t.map_name, t.map_index, t.pair_index)]
            for t in ok
            if ref.get((t.map_name, t.map_index, t.pair_index), 0.0) > 0
        ]
        times = np.array([t.time_s for t in ok]) * 1e3
        rows.append(
            {
                "map": map_name,
                "planner": planner,
                "pairs": len(ts),
                "success_rate": len(ok) / len(ts),
                "length_mean_m": float(np.mean([t.length_m for t in ok])) if ok else math.nan,
                "length_ratio_to_astar": float(np.mean(ratios)) if ratios else math.nan,
                "time_median_ms": float(np.median(times)) if ok else math.nan,
                "time_p95_ms": float(np.percentile(times, 95)) if ok else math.nan,
                "expanded_mean": float(np.mean([t.expanded for t in ok])) if ok else math.nan,
            }
        )
    return rows


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    head = (
        "| map | planner | pairs | success | length [m] | length / A* | time median [ms] | time p95 [ms] | expanded |"
    )
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['map']} | {r['planner']} | {r['pairs']} | {100 * r['success_rate']:.1f}% | "
            f"{r['length_mean_m']:.3f} | {r['length_ratio_to_astar']:.3f} | {r['time_median_ms']:.2f} | "
            f"{r['time_p95_ms']:.2f} | {r['expanded_mean']:.0f} |"
        )
    return "\n".join(lines)


def write_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    with open(path, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)


def build_maps(
    pairs: int, seed: int, *, map_yaml: str | Path | None = None, maps_per_density: int = 5
) -> dict[str, list[tuple[OccupancyGrid, list[tuple[FloatArray, FloatArray]]]]]:
    """The benchmark suite: the turtlebot3 map (or ``map_yaml``) and the random maps, ``pairs`` pairs each."""
    rng = np.random.default_rng(seed)
    if map_yaml is not None:
        from navgym.slam.map_io import load_map

        name, grid, anchor = "slam_map", load_map(map_yaml), None
    else:
        from navgym.worlds import make_world

        name, grid, anchor = "turtlebot3_world", turtlebot3_grid(), make_world("turtlebot3_world").default_start[:2]
    maps = {name: [(grid, sample_pairs(grid, rng, pairs, anchor_xy=anchor))]}
    k = max(1, min(maps_per_density, pairs))
    for d in DENSITIES:
        items = []
        for i in range(k):
            g = random_obstacle_grid(rng, d)
            n_i = pairs // k + (1 if i < pairs % k else 0)
            items.append((g, sample_pairs(g, rng, n_i)))
        maps[f"random {round(100 * d)}%"] = items
    return maps


def plot(
    path: Path,
    grid: OccupancyGrid,
    example: Mapping[str, FloatArray | None],
    rows: Sequence[Mapping[str, Any]],
    title: str,
) -> None:
    """planners.png: the example paths on one map (left) and bar charts of the summary (right). Drawn on
    an Agg canvas through the object API: the caller's matplotlib backend and pyplot figures are untouched."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(17, 8), layout="constrained")
    FigureCanvasAgg(fig)
    sub: Any = fig.subfigures(1, 2, width_ratios=[1.0, 1.25])
    ax = sub[0].subplots()
    cm = costmap_from_grid(grid)
    img = np.where(cm.obstacle, 0.0, np.where(cm.free, 1.0, 0.75))
    ax.imshow(img, origin="lower", extent=grid.extent_m, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    colors = {"A*": "tab:blue", "Dijkstra": "tab:orange", "RRT": "tab:green", "RRT raw": "tab:green"}
    styles = {"A*": ("-", 4.0), "Dijkstra": ("--", 2.0), "RRT": ("-", 2.0), "RRT raw": (":", 1.5)}
    for name, p in example.items():
        if p is None:
            continue
        ls, lw = styles.get(name, ("-", 2.0))
        ax.plot(p[:, 0], p[:, 1], ls, lw=lw, color=colors.get(name), label=f"{name} ({path_length(p):.2f} m)")
    first = next(p for p in example.values() if p is not None)
    ax.plot(*first[0], "ko", ms=9, label="start")
    ax.plot(*first[-1], "k*", ms=14, label="goal")
    ax.set_title(title + "\n(black: obstacle, grey: inflated by the robot radius)", fontsize=12)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=11)
    axes: Any = sub[1].subplots(2, 2)
    maps = list(dict.fromkeys(r["map"] for r in rows))
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    x = np.arange(len(maps))
    width = 0.8 / len(planners)
    metrics = [
        ("success_rate", "success rate", False),
        ("length_ratio_to_astar", "path length / A* length", False),
        ("time_median_ms", "planning time, median [ms]", True),
        ("expanded_mean", "nodes expanded, mean (RRT: tree nodes)", True),
    ]
    for a, (key, label, logy) in zip(axes.ravel(), metrics, strict=True):
        for i, pl in enumerate(planners):
            vals = [next(r[key] for r in rows if r["map"] == m and r["planner"] == pl) for m in maps]
            a.bar(x + (i - (len(planners) - 1) / 2) * width, vals, width, label=pl, color=colors.get(pl))
        a.set_xticks(x, [m.replace("_", " ").replace(" ", "\n", 1) for m in maps], fontsize=10)
        a.set_title(label, fontsize=12)
        if logy:
            a.set_yscale("log")
        if key == "success_rate":
            a.set_ylim(0, 1.05)
        if key == "length_ratio_to_astar":
            a.axhline(1.0, color="k", lw=0.8)
            a.set_ylim(0.8, None)
        a.grid(axis="y", alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    sub[1].legend(handles, labels, loc="outside upper center", ncol=len(planners), fontsize=12)
    fig.savefig(path, dpi=110)


def example_paths(
    grid: OccupancyGrid, start: FloatArray, goal: FloatArray, planners: Mapping[str, Planner]
) -> dict[str, FloatArray | None]:
    out: dict[str, FloatArray | None] = {}
    for name, pl in planners.items():
        try:
            res = pl.plan(grid, start, goal)
        except PlanningError:
            out[name] = None
            continue
        out[name] = res.path
        if res.raw_path is not None:
            out[f"{name} raw"] = res.raw_path
    return out


def compare(
    out_dir: str | Path, pairs: int = 50, seed: int = 0, *, map_yaml: str | Path | None = None, progress: bool = True
) -> list[dict[str, Any]]:
    """Run the whole comparison and write planners.md, planners.csv and planners.png into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    maps = build_maps(pairs, seed, map_yaml=map_yaml)
    planners = default_planners(seed)
    trials = run_trials(maps, planners, progress=progress)
    rows = summarize(trials)
    table = markdown_table(rows)
    (out / "planners.md").write_text(f"# Planner comparison (seed {seed}, {pairs} pairs per map family)\n\n{table}\n")
    write_csv(rows, out / "planners.csv")
    with open(out / "planners_trials.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(asdict(trials[0])))
        wr.writeheader()
        wr.writerows(asdict(t) for t in trials)
    name, items = next(iter(maps.items()))
    grid, prs = items[0]
    s, g = max(prs, key=lambda p: float(np.hypot(*(p[1] - p[0]))))  # the longest pair shows the most
    plot(out / "planners.png", grid, example_paths(grid, s, g, planners), rows, f"{name}: one start-goal pair")
    log.info("planner comparison written to %s", out)
    return rows

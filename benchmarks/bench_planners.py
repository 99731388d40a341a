"""Planner speed on a 384 x 384 grid (the TurtleBot3 reference map size at 0.05 m): the numba A* and
Dijkstra against a plain pure-Python heapq A* on the same costmap (same costs, same corner rule),
costmap inflation time, RRT time, numba compile time, and a short planner comparison.

What each timed call contains (all on the same prebuilt, inflated Costmap and the same start/goal):
- baseline: ``python_astar`` on the costmap's free cells as nested lists (converted once, outside the timing,
  which only makes the baseline faster), returning the cost;
- numba A* / Dijkstra: ``planner.plan(cm, start, goal)`` on a planner built once and warmed (its workspace
  arrays allocated), the way an agent replans: endpoint checks, the search (padding the grid into the
  workspace, the search loop, path reconstruction), conversion to world coordinates and the PlanResult. The
  same call on a fresh planner each time (workspace allocated and first touched inside the call) is reported
  as well. Each figure is the best of the same number of runs, with the median beside it."""

from __future__ import annotations

import heapq
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from navgym.eval.planner_compare import (
    build_maps,
    default_planners,
    markdown_table,
    random_obstacle_grid,
    run_trials,
    sample_pairs,
    summarize,
)
from navgym.planners import (
    AStarPlanner,
    Costmap,
    CostmapConfig,
    DijkstraPlanner,
    RRTPlanner,
    RRTStarPlanner,
    build_costmap,
)

SIZE = 384
RES_M = 0.05


def python_astar(free: list[list[bool]], res: float, s_rc: tuple[int, int], g_rc: tuple[int, int]) -> tuple[float, int]:
    """The baseline: textbook A* (Algorithm 2) with heapq over cells, 8-connected, no corner cutting."""
    h, w = len(free), len(free[0])
    gr, gc = g_rc
    g = {s_rc: 0.0}
    closed: set[tuple[int, int]] = set()
    heap = [(res * math.hypot(s_rc[0] - gr, s_rc[1] - gc), 0.0, s_rc)]
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    while heap:
        _, gn, n = heapq.heappop(heap)
        if n in closed:
            continue
        closed.add(n)
        if n == g_rc:
            return gn, len(closed)
        r, c = n
        for dr, dc in moves:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w and free[rr][cc]):
                continue
            if dr and dc and not (free[r][cc] and free[rr][c]):
                continue
            ng = gn + (res * math.sqrt(2.0) if dr and dc else res)
            if ng < g.get((rr, cc), math.inf):
                g[(rr, cc)] = ng
                heapq.heappush(heap, (ng + res * math.hypot(rr - gr, cc - gc), ng, (rr, cc)))
    return math.inf, len(closed)


def _best_time(fn, n: int) -> tuple[float, object]:
    """Best of ``n`` runs (timeit's rule: the minimum is the least disturbed by other load on the machine)."""
    t, _, out = _best_median(fn, n)
    return t, out


def _best_median(fn, n: int) -> tuple[float, float, object]:
    """(best, median) of ``n`` runs and the last output."""
    ts, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.min(ts)), float(np.median(ts)), out


def _cold_compile_s() -> float:
    """First A* call in a fresh process with an empty numba cache: the real JIT compile time."""
    code = (
        "import time, numpy as np; from navgym.planners import AStarPlanner, CostmapConfig, costmap_from_grid; from navgym.slam.grid import "
        "OccupancyGrid; g = OccupancyGrid.from_array(np.zeros((8, 8), dtype=int), 0.05); t = time.perf_counter(); "
        "AStarPlanner().plan(costmap_from_grid(g, CostmapConfig(inflation_radius_m=0.0)), (0.01, 0.01), (0.39, 0.39)); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    tiny = build_costmap(np.zeros((4, 4)), RES_M, config=CostmapConfig(inflation_radius_m=0.0))
    AStarPlanner().plan(tiny, (0.01, 0.01), (0.19, 0.19))
    first_call_s = time.perf_counter() - t0  # compile, or load from numba's on-disk cache
    RRTPlanner().plan(tiny, (0.01, 0.01), (0.19, 0.19))  # warm the segment check too
    cold_s = _cold_compile_s()

    grid = random_obstacle_grid(rng, 0.15, shape=(SIZE, SIZE), resolution_m=RES_M)
    values = grid.to_ros()
    pairs = sample_pairs(grid, rng, 40, min_distance_m=10.0)
    s, g = max(pairs, key=lambda p: float(np.hypot(*(p[1] - p[0]))))
    t_infl, cm = _best_time(lambda: build_costmap(values, RES_M), 21)
    assert isinstance(cm, Costmap)
    t_edt, _ = _best_time(lambda: build_costmap(values, RES_M, config=CostmapConfig(gradient_radius_m=0.3)), 11)
    s_rc, g_rc = (tuple(int(v) for v in cm.world_to_cell(p)) for p in (s, g))

    astar, dijkstra = AStarPlanner(), DijkstraPlanner()
    astar.plan(cm, s, g), dijkstra.plan(cm, s, g)  # allocate the workspaces once, as a replanning agent does
    free_lists = cm.free.tolist()
    n_runs = 15
    t_a, m_a, ra = _best_median(lambda: astar.plan(cm, s, g), n_runs)
    t_d, m_d, rd = _best_median(lambda: dijkstra.plan(cm, s, g), n_runs)
    t_py, m_py, (py_cost, py_expanded) = _best_median(  # type: ignore[misc]
        lambda: python_astar(free_lists, cm.resolution_m, s_rc, g_rc), n_runs
    )
    t_a_cold, _ = _best_time(lambda: AStarPlanner().plan(cm, s, g), n_runs)
    t_d_cold, _ = _best_time(lambda: DijkstraPlanner().plan(cm, s, g), n_runs)
    rrt_times, rrt_ok = [], 0
    for seed in range(5):
        t1 = time.perf_counter()
        try:
            RRTPlanner(seed=seed).plan(cm, s, g)
            rrt_ok += 1
        except Exception:  # a budget failure is reported, not fatal
            pass
        rrt_times.append(time.perf_counter() - t1)
    t_star, star = _best_time(lambda: RRTStarPlanner(seed=0).plan(cm, s, g), 3)
    rrt0 = RRTPlanner(seed=0).plan(cm, s, g)
    equal_a = math.isclose(ra.cost_m, py_cost, rel_tol=1e-9)  # type: ignore[union-attr]
    equal_d = math.isclose(rd.cost_m, py_cost, rel_tol=1e-9)  # type: ignore[union-attr]

    print(f"grid {SIZE}x{SIZE} at {RES_M} m, 15% random blocks, start {np.round(s, 2)} goal {np.round(g, 2)}\n")
    print("| measurement | value | target |")
    print("|---|---:|---|")
    print(f"| inflation by the robot radius (build_costmap, best of 21) | {1e3 * t_infl:.2f} ms | < 5 ms |")
    print(f"| costmap with the cost gradient (full EDT, best of 11) | {1e3 * t_edt:.2f} ms | |")
    print(
        f"| pure-Python heapq A* (best / median of {n_runs}) | {1e3 * t_py:.0f} / {1e3 * m_py:.0f} ms, "
        f"cost {py_cost:.6f} m, {py_expanded} expanded | baseline |"
    )
    for name, t, m, r, cold in (("A*", t_a, m_a, ra, t_a_cold), ("Dijkstra", t_d, m_d, rd, t_d_cold)):
        print(
            f"| numba {name}: plan() on a reused planner (best / median of {n_runs}) | {1e3 * t:.2f} / "
            f"{1e3 * m:.2f} ms, cost {r.cost_m:.6f} m, {r.expanded} expanded | |"  # type: ignore[union-attr]
        )
        print(
            f"| numba {name}: plan() on a new planner each call (workspace allocated inside) | {1e3 * cold:.2f} ms | |"
        )
    print(f"| speedup A* vs pure Python (best / median) | {t_py / t_a:.1f}x / {m_py / m_a:.1f}x | >= 20x |")
    print(f"| speedup Dijkstra vs pure Python (best / median) | {t_py / t_d:.1f}x / {m_py / m_d:.1f}x | >= 20x |")
    print(f"| cost equal (A* / Dijkstra vs pure Python) | {equal_a} / {equal_d} | True / True |")
    print(f"| RRT (5 seeds) | median {1e3 * float(np.median(rrt_times)):.0f} ms, {rrt_ok}/5 solved | |")
    print(
        f"| RRT* (seed 0, 2000 refine iterations, best of 3) | {1e3 * t_star:.0f} ms, "
        f"raw {star.raw_cost_m:.2f} m vs RRT raw "  # type: ignore[union-attr]
        f"{rrt0.raw_cost_m:.2f} m (smoothed {star.cost_m:.2f} vs {rrt0.cost_m:.2f}) | |"  # type: ignore[union-attr]
    )
    print(f"| numba first A* call in this process (cache load or compile) | {first_call_s:.2f} s | excluded |")
    print(f"| numba cold compile of the search kernel (empty cache, fresh process) | {cold_s:.2f} s | excluded |")
    if not (equal_a and equal_d):
        print("\n**COST MISMATCH between the numba search and the pure-Python baseline**")

    print("\nPlanner comparison (10 pairs per map family, seed 0; `navgym planners` runs 50):\n")
    maps = build_maps(10, 0)
    print(markdown_table(summarize(run_trials(maps, default_planners(0), progress=False))))


if __name__ == "__main__":
    main()

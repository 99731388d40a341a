"""Planner speed against peers run in this process on the same costmaps (``bench`` extra; a missing peer is
skipped and said so): pyastar2d (C++ A*) and scipy.sparse.csgraph for A*/Dijkstra on 200 and 400 S-mazes
and a 15 %-random 384 x 384 map, OMPL's RRT / RRT-Connect (its Python bindings take validity checks only as
Python callables: OMPL gets a one-lookup state check and a MotionValidator running navgym's compiled edge
check) over 20 seeds with success, median solve time, raw and smoothed lengths. Every kernel is warmed
before timing; cold compile times are reported separately. Then, on a 384 x 384 grid (the TurtleBot3
reference map size at 0.05 m): the numba A* and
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

import contextlib
import functools
import heapq
import importlib
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks._peers import corner_cuts, csgraph_of, octile_length, s_maze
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
    PlanningError,
    RRTConnectPlanner,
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


def _cold_compile_s(code: str) -> float:
    """The seconds that ``code`` prints last, run in a fresh process with an empty numba cache (its first
    call of a kernel is then the real JIT compile time)."""
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


COLD_ASTAR = (  # the first A* call
    "import time, numpy as np; from navgym.planners import AStarPlanner, CostmapConfig, costmap_from_grid; "
    "from navgym.slam.grid import OccupancyGrid; g = OccupancyGrid.from_array(np.zeros((8, 8), dtype=int), 0.05); "
    "cm = costmap_from_grid(g, CostmapConfig(inflation_radius_m=0.0)); t = time.perf_counter(); "
    "AStarPlanner().plan(cm, (0.01, 0.01), (0.39, 0.39)); print(time.perf_counter() - t)"
)
COLD_RRT = (  # the first RRT + RRT-Connect calls
    "import time, numpy as np; from navgym.planners import RRTPlanner, RRTConnectPlanner, build_costmap; "
    "cm = build_costmap(np.zeros((8, 8)), 0.05); t = time.perf_counter(); "
    "RRTPlanner().plan(cm, (0.11, 0.11), (0.29, 0.29)); RRTConnectPlanner().plan(cm, (0.11, 0.11), (0.29, 0.29)); "
    "print(time.perf_counter() - t)"
)


def _median(fn, n: int) -> tuple[float, object]:
    """(median time, last output) of ``n`` runs after one warm-up call."""
    fn()
    _, median, out = _best_median(fn, n)
    return median, out


def _peer(name: str):
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


def _benchmark_maps(rng: np.random.Generator) -> dict[str, tuple[Costmap, np.ndarray, np.ndarray]]:
    """S-mazes 200 / 400 and the 15 % random 384 x 384 map, robot-radius costmaps, far start/goal."""
    maps = {}
    for size in (200, 400):
        cm = build_costmap(s_maze(size), RES_M)
        s = cm.cell_to_world(np.array([5, 5])) + 0.01
        g = cm.cell_to_world(np.argwhere(cm.free)[-1]) - 0.01
        maps[f"S-maze {size}"] = (cm, s, g)
    grid = random_obstacle_grid(rng, 0.15, shape=(SIZE, SIZE), resolution_m=RES_M)
    cm = build_costmap(grid.to_ros(), RES_M)
    pairs = sample_pairs(grid, rng, 40, min_distance_m=10.0)
    s, g = max(pairs, key=lambda p: float(np.hypot(*(p[1] - p[0]))))
    maps[f"random 15% {SIZE}"] = (cm, s, g)
    return maps


def grid_peers_table(maps: dict, n_runs: int) -> None:
    from scipy.sparse.csgraph import dijkstra as cs_dijkstra

    pyastar2d = _peer("pyastar2d")
    if pyastar2d is None:
        print("pyastar2d not installed (pip install -e .[bench]): its rows are skipped\n")
    print(
        "| map | planner | median [ms] | ratio to pyastar2d | ratio to navgym Dijkstra | cost [m] | octile-optimal "
        "| corner cuts | expanded |"
    )
    print("|---|---|---:|---:|---:|---:|---|---:|---:|")
    for name, (cm, s, g) in maps.items():
        s_rc, g_rc = (tuple(int(v) for v in cm.world_to_cell(p)) for p in (s, g))
        graph = csgraph_of(cm.free, cm.resolution_m)
        w = cm.shape[1]
        src = s_rc[0] * w + s_rc[1]
        t_cs, dist = _median(functools.partial(cs_dijkstra, graph, indices=src), max(3, n_runs // 3))
        opt = float(dist[g_rc[0] * w + g_rc[1]])  # type: ignore[index]
        t_py = math.nan
        if pyastar2d is not None:
            weights = np.where(cm.free, 1.0, np.inf).astype(np.float32)
            py_call = functools.partial(pyastar2d.astar_path, weights, s_rc, g_rc, allow_diagonal=True)
            t_py, cells = _median(py_call, n_runs)
            c = np.asarray(cells)
            py_len = octile_length(c, cm.resolution_m)
            print(
                f"| {name} | pyastar2d (C++) | {1e3 * t_py:.2f} | 1.00 | | {py_len:.3f} | "
                f"{math.isclose(py_len, opt, rel_tol=1e-9)} ({py_len / opt:.3f}x) | {corner_cuts(cm.free, c)} | |"
            )
        print(
            f"| {name} | scipy csgraph Dijkstra (one source, all targets) | {1e3 * t_cs:.2f} | "
            f"{t_cs / t_py:.2f} | | {opt:.3f} | True | 0 | |"
        )
        rows = []
        for label, planner in (
            ("navgym A* (jump points)", AStarPlanner()),
            ("navgym A* (cells, jump_points=False)", AStarPlanner(jump_points=False)),
            ("navgym Dijkstra", DijkstraPlanner()),
        ):
            t, r = _median(functools.partial(planner.plan, cm, s, g), n_runs)
            rows.append((label, t, r))
        t_dij = rows[-1][1]
        for label, t, r in rows:
            cells = cm.world_to_cell(r.path)  # type: ignore[union-attr]
            print(
                f"| {name} | {label} | {1e3 * t:.2f} | {t / t_py:.2f} | {t / t_dij:.2f} | "
                f"{r.cost_m:.3f} | {math.isclose(r.cost_m, opt, rel_tol=1e-9)} | "  # type: ignore[union-attr]
                f"{corner_cuts(cm.free, cells)} | {r.expanded} |"  # type: ignore[union-attr]
            )


def sampling_table(maps: dict, seeds: int) -> None:
    ompl = _peer("ompl")
    if ompl is None:
        print("ompl not installed (pip install -e .[bench]): its rows are skipped\n")
    print("| map | planner | success | median time [ms] | ratio to OMPL | raw length [m] | smoothed length [m] |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, (cm, s, g) in maps.items():
        ompl_t: dict[str, float] = {}
        rows = []
        if ompl is not None:
            from benchmarks._peers import OMPLAdapter

            adapter = OMPLAdapter(cm)
            adapter.plan("RRTConnect", s, g, 0.25, 0.05, 0.25, 1.0)  # warm-up
            for kind in ("RRT", "RRTConnect"):
                res = [adapter.plan(kind, s, g, 0.25, 0.05, 0.25, 10.0) for _ in range(seeds)]
                ok = [r for r in res if r[0]]
                ompl_t[kind] = float(np.median([r[1] for r in ok])) if ok else math.nan
                rows.append((f"OMPL {kind}", len(ok), ompl_t[kind], ompl_t[kind], ok))
        for planner, kind in ((RRTPlanner(), "RRT"), (RRTConnectPlanner(), "RRTConnect")):
            with contextlib.suppress(PlanningError):  # warm-up: free-space labels are cached per costmap
                planner.plan(cm, s, g, rng=np.random.default_rng(10_000))
            ok, times = [], []
            for seed in range(seeds):
                t0 = time.perf_counter()
                try:
                    r = planner.plan(cm, s, g, rng=np.random.default_rng(seed))
                    times.append(time.perf_counter() - t0)
                    ok.append((True, 0.0, r.raw_cost_m, r.cost_m))
                except PlanningError:
                    pass
            t = float(np.median(times)) if times else math.nan
            rows.append((f"navgym {planner.name}", len(ok), t, ompl_t.get(kind, math.nan), ok))
        for label, n_ok, t, ref, ok in rows:
            ratio = t / ref if math.isfinite(ref) else math.nan
            raw = float(np.median([r[2] for r in ok])) if ok else math.nan
            smooth = float(np.median([r[3] for r in ok])) if ok else math.nan
            print(f"| {name} | {label} | {n_ok}/{seeds} | {1e3 * t:.2f} | {ratio:.2f} | {raw:.2f} | {smooth:.2f} |")


def main() -> None:
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    tiny = build_costmap(np.zeros((4, 4)), RES_M, config=CostmapConfig(inflation_radius_m=0.0))
    AStarPlanner().plan(tiny, (0.01, 0.01), (0.19, 0.19))
    first_call_s = time.perf_counter() - t0  # compile, or load from numba's on-disk cache
    for cls in (DijkstraPlanner, RRTPlanner, RRTStarPlanner, RRTConnectPlanner):
        cls().plan(tiny, (0.01, 0.01), (0.19, 0.19))  # warm every kernel: no compile inside timed figures
    cold_s, cold_rrt_s = _cold_compile_s(COLD_ASTAR), _cold_compile_s(COLD_RRT)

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
        lambda: python_astar(free_lists, cm.resolution_m, s_rc, g_rc), 5
    )
    t_a_cold, _ = _best_time(lambda: AStarPlanner().plan(cm, s, g), n_runs)
    t_d_cold, _ = _best_time(lambda: DijkstraPlanner().plan(cm, s, g), n_runs)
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
        f"| pure-Python heapq A* (best / median of 5) | {1e3 * t_py:.0f} / {1e3 * m_py:.0f} ms, "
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
    print(
        f"| RRT* (seed 0, 2000 refine iterations, best of 3) | {1e3 * t_star:.0f} ms, "
        f"raw {star.raw_cost_m:.2f} m vs RRT raw "  # type: ignore[union-attr]
        f"{rrt0.raw_cost_m:.2f} m (smoothed {star.cost_m:.2f} vs {rrt0.cost_m:.2f}) | |"  # type: ignore[union-attr]
    )
    print(f"| numba first A* call in this process (cache load or compile) | {first_call_s:.2f} s | excluded |")
    print(f"| numba cold compile of the search kernel (empty cache, fresh process) | {cold_s:.2f} s | excluded |")
    print(f"| numba cold compile of RRT + RRT-Connect (empty cache, fresh process) | {cold_rrt_s:.2f} s | excluded |")
    if not (equal_a and equal_d):
        print("\n**COST MISMATCH between the numba search and the pure-Python baseline**")

    maps = _benchmark_maps(np.random.default_rng(0))
    print("\nGrid search against peers, same costmaps (robot-radius inflation), medians of 15 warm runs:\n")
    grid_peers_table(maps, 15)
    print("\nSampling planners against OMPL (step 0.25 m, goal bias 0.05, tolerance 0.25 m), 20 seeds each:\n")
    sampling_table({k: v for k, v in maps.items() if k != "S-maze 400"}, 20)

    print("\nPlanner comparison (10 pairs per map family, seed 0; `navgym planners` runs 50):\n")
    comparison = build_maps(10, 0)
    print(markdown_table(summarize(run_trials(comparison, default_planners(0), progress=False))))


if __name__ == "__main__":
    main()

"""A* and Dijkstra: optimal against an independent scipy.sparse.csgraph Dijkstra, endpoints exact, every
touched cell free, A* never expands more than Dijkstra, typed failures."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from navgym.planners import (
    AStarPlanner,
    BudgetExhaustedError,
    CostmapConfig,
    DijkstraPlanner,
    GoalOccupiedError,
    NoPathError,
    OutOfMapError,
    PlanningError,
    StartOccupiedError,
    costmap_from_grid,
    make_planner,
    path_collides,
)
from navgym.slam.grid import OccupancyGrid
from tests.planners.test_paths import polyline_free_reference


def reference_cost(free: np.ndarray, penalty: np.ndarray | None, weight: float, res: float, s, g) -> float:
    """Shortest cost on the 8-connected graph (diagonals only past two free side cells), by csgraph."""
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for dr, dc in [(0, 1), (1, 0), (1, 1), (1, -1), (0, -1), (-1, 0), (-1, -1), (-1, 1)]:
        for r in range(h):
            for c in range(w):
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w and free[r, c] and free[rr, cc]):
                    continue
                if dr and dc and not (free[r, cc] and free[rr, c]):
                    continue
                step = res * math.hypot(dr, dc)
                if penalty is not None:
                    step *= 1.0 + weight * 0.5 * (penalty[r, c] + penalty[rr, cc])
                rows.append(idx[r, c])
                cols.append(idx[rr, cc])
                wts.append(step)
    m = coo_matrix((wts, (rows, cols)), shape=(h * w, h * w)).tocsr()
    return float(dijkstra(m, indices=idx[s])[idx[g]])


def path_graph_cost(cm, path: np.ndarray) -> float:
    """Cost of the cell sequence behind a returned path, recomputed from its points."""
    cells = cm.world_to_cell(path)
    total = 0.0
    for a, b in itertools.pairwise(cells):
        d = np.abs(b - a)
        assert d.max() <= 1, "consecutive path cells must be 8-neighbours"
        step = cm.resolution_m * math.hypot(*d)
        if cm.penalty is not None:
            step *= 1.0 + cm.config.gradient_weight * 0.5 * (cm.penalty[tuple(a)] + cm.penalty[tuple(b)])
        total += step
    return total


def random_problem(seed: int, density: float, unknown: float):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(3, 28, size=2)
    v = np.where(rng.random((h, w)) < density, 100, rng.integers(0, 50, size=(h, w)))
    v[rng.random((h, w)) < unknown] = -1
    res = float(rng.choice([0.05, 0.1]))
    origin = (float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)))
    return rng, OccupancyGrid.from_array(v, res, origin)


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.45),
    unknown=st.sampled_from([0.0, 0.1]),
    unknown_ok=st.booleans(),
    inflation=st.sampled_from([0.0, 0.05, 0.105]),
    band=st.sampled_from([0.0, 0.25]),
    jps=st.booleans(),
)
def test_optimal_equal_costs_and_free_paths(
    seed: int, density: float, unknown: float, unknown_ok: bool, inflation: float, band: float, jps: bool
) -> None:
    rng, grid = random_problem(seed, density, unknown)
    cfg = CostmapConfig(inflation_radius_m=inflation, unknown_traversable=unknown_ok, gradient_radius_m=band)
    astar, dijk = AStarPlanner(jump_points=jps), DijkstraPlanner()  # jump point search or A* over cells
    cm = costmap_from_grid(grid, cfg)
    free_cells = np.argwhere(cm.free)
    assume(len(free_cells) >= 1)
    s_rc, g_rc = (tuple(free_cells[rng.integers(len(free_cells))]) for _ in range(2))
    # any point inside the start / goal cells, given as (x, y) or (x, y, theta)
    s = cm.cell_to_world(np.array(s_rc)) + rng.uniform(-0.49, 0.49, 2) * cm.resolution_m
    g = cm.cell_to_world(np.array(g_rc)) + rng.uniform(-0.49, 0.49, 2) * cm.resolution_m
    g3 = (g[0], g[1], float(rng.uniform(-np.pi, np.pi)))
    ref = reference_cost(cm.free, cm.penalty, cm.config.gradient_weight, cm.resolution_m, s_rc, g_rc)
    if not np.isfinite(ref):
        for planner in (astar, dijk):
            with pytest.raises(NoPathError):
                planner.plan(cm, s, g3)
        return
    a, d = astar.plan(cm, s, g3), dijk.plan(cm, s, g3)
    assert a.cost_m == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert d.cost_m == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert a.expanded <= d.expanded
    for res in (a, d):
        assert res.path.ndim == 2 and res.path.shape[1] == 2 and len(res.path) >= 2
        np.testing.assert_array_equal(res.path[0], s)
        np.testing.assert_array_equal(res.path[-1], g)
        assert polyline_free_reference(cm.free, res.path, cm.resolution_m, cm.origin_xy)
        assert path_graph_cost(cm, res.path) == pytest.approx(res.cost_m, rel=1e-9, abs=1e-12)
        assert res.time_s >= 0 and res.raw_path is None


@pytest.mark.parametrize("density", [0.1, 0.2, 0.3])
def test_jump_point_search_is_optimal_on_block_maps(density: float) -> None:
    """On the comparison's 100 x 100 block maps (long straight runs, many forced neighbours) jump point search,
    A* over cells and Dijkstra all return the csgraph optimum, through free cells, without corner cutting."""
    from navgym.eval.planner_compare import random_obstacle_grid

    rng = np.random.default_rng(int(density * 100))
    cm = costmap_from_grid(random_obstacle_grid(rng, density))
    graph_free = np.argwhere(cm.free)
    for _ in range(8):
        s_rc, g_rc = (tuple(graph_free[rng.integers(len(graph_free))]) for _ in range(2))
        ref = reference_cost(cm.free, None, 1.0, cm.resolution_m, s_rc, g_rc)
        s, g = cm.cell_to_world(np.array(s_rc)), cm.cell_to_world(np.array(g_rc))
        planners = (AStarPlanner(), AStarPlanner(jump_points=False), DijkstraPlanner())
        if not np.isfinite(ref):
            for planner in planners:
                with pytest.raises(NoPathError):
                    planner.plan(cm, s, g)
            continue
        jps, cells, dijk = (p.plan(cm, s, g) for p in planners)
        for res in (jps, cells, dijk):
            assert res.cost_m == pytest.approx(ref, rel=1e-9)
            assert path_graph_cost(cm, res.path) == pytest.approx(ref, rel=1e-9)
            assert polyline_free_reference(cm.free, res.path, cm.resolution_m, cm.origin_xy)
        assert jps.expanded <= cells.expanded <= dijk.expanded


def test_walled_off_goal_raises_no_path() -> None:
    v = np.zeros((30, 30), dtype=int)
    v[10:21, 10] = v[10:21, 20] = v[10, 10:21] = v[20, 10:21] = 100  # closed square room
    grid = OccupancyGrid.from_array(v, 0.05)
    for planner in (AStarPlanner(), DijkstraPlanner()):
        with pytest.raises(NoPathError, match=r"\(0\.100, 0\.100\).*\(0\.775, 0\.775\)"):
            planner.plan(grid, (0.1, 0.1), (0.775, 0.775))
    # a one-cell diagonal gap is not a passage: no corner cutting
    v = np.zeros((6, 6), dtype=int)
    v[np.arange(6), np.arange(6)[::-1]] = 100
    grid = OccupancyGrid.from_array(v, 0.05)
    with pytest.raises(NoPathError):
        bare = costmap_from_grid(grid, CostmapConfig(inflation_radius_m=0.0))
        AStarPlanner().plan(bare, (0.025, 0.025), (0.275, 0.275))


def test_occupied_and_out_of_map_raise_typed_errors() -> None:
    v = np.zeros((20, 20), dtype=int)
    v[10, 10] = 100
    v[0, 19] = -1
    grid = OccupancyGrid.from_array(v, 0.05, (1.0, 2.0))
    p = AStarPlanner()
    free_xy = (1.1, 2.1)
    with pytest.raises(StartOccupiedError, match=r"start \(1\.525, 2\.525\).*occupied"):
        p.plan(grid, (1.525, 2.525), free_xy)
    with pytest.raises(GoalOccupiedError, match=r"goal \(1\.600, 2\.525\).*inflation"):
        p.plan(grid, free_xy, (1.6, 2.525))
    with pytest.raises(GoalOccupiedError, match="unknown"):
        p.plan(grid, free_xy, (1.975, 2.025))
    explore = costmap_from_grid(grid, CostmapConfig(unknown_traversable=True))
    assert AStarPlanner().plan(explore, free_xy, (1.975, 2.025)).path[-1, 0] == 1.975
    with pytest.raises(OutOfMapError, match=r"goal \(0\.500, 2\.100\)"):
        p.plan(grid, free_xy, (0.5, 2.1))
    with pytest.raises(OutOfMapError, match="start"):
        p.plan(grid, (1.1, 3.0), free_xy)
    assert issubclass(OutOfMapError, PlanningError) and issubclass(BudgetExhaustedError, PlanningError)
    with pytest.raises(ValueError, match="start"):
        p.plan(grid, (np.nan, 1.0), free_xy)


def test_budget_same_cell_and_factory() -> None:
    grid = OccupancyGrid.from_array(np.zeros((40, 40), dtype=int), 0.05)
    with pytest.raises(BudgetExhaustedError, match="max_expansions=5"):
        DijkstraPlanner(max_expansions=5).plan(grid, (0.3, 0.3), (1.7, 1.7))
    walled = np.zeros((40, 40), dtype=int)
    walled[:30, 20] = 100  # the jump point search needs the start, a corner jump point and the goal
    for jps in (True, False):
        with pytest.raises(BudgetExhaustedError, match="max_expansions=2"):
            AStarPlanner(max_expansions=2, jump_points=jps).plan(
                OccupancyGrid.from_array(walled, 0.05), (0.3, 0.3), (1.7, 0.3)
            )
    r = AStarPlanner().plan(grid, (0.51, 0.51), (0.52, 0.53))
    assert r.cost_m == 0.0 and r.expanded == 1 and len(r.path) == 2
    # open grid: A* over cells with the consistent heuristic and g tie-break walks straight to the goal;
    # jump point search expands the start and the goal, one straight jump apart
    r = AStarPlanner(jump_points=False).plan(grid, (0.325, 0.325), (1.675, 0.325))
    assert r.expanded == 28 and r.cost_m == pytest.approx(27 * 0.05)
    r = AStarPlanner().plan(grid, (0.325, 0.325), (1.675, 0.325))
    assert r.expanded == 2 and r.cost_m == pytest.approx(27 * 0.05) and len(r.path) == 28
    with pytest.raises(TypeError):
        DijkstraPlanner(jump_points=True)  # type: ignore[call-arg]  # an A* option, not accepted elsewhere
    assert isinstance(make_planner("astar"), AStarPlanner)
    assert isinstance(make_planner("Dijkstra", max_expansions=10), DijkstraPlanner)
    with pytest.raises(ValueError, match="unknown planner"):
        make_planner("bfs")
    with pytest.raises(ValueError, match="max_expansions"):
        AStarPlanner(max_expansions=0)


@pytest.mark.parametrize("name", ["astar", "dijkstra", "rrt", "rrtstar", "rrtconnect"])
def test_planners_take_search_parameters_only(name: str) -> None:
    """Nav2's split: an inflation radius given to a planner is refused (it used to be ignored silently
    whenever a costmap was passed); the costmap carries it, and a raw grid means the default costmap."""
    with pytest.raises(TypeError, match=r"inflation_radius_m.*costmap"):
        make_planner(name, inflation_radius_m=0.5)
    with pytest.raises(TypeError, match="unknown_traversable"):
        make_planner(name, unknown_traversable=True)
    with pytest.raises(TypeError):
        type(make_planner(name))(inflation_radius_m=0.5)  # the constructors have no such argument
    v = np.zeros((40, 40), dtype=int)
    v[:36, 20] = 100  # a wall with a 0.2 m gap at the top: open at the robot radius, closed at 0.3 m
    grid = OccupancyGrid.from_array(v, 0.05)
    s, g = (0.3, 0.3), (1.7, 0.3)
    planner = make_planner(name)
    by_grid = planner.plan(grid, s, g)
    by_default = planner.plan(costmap_from_grid(grid), s, g)
    np.testing.assert_array_equal(by_grid.path, by_default.path)
    assert not path_collides(grid, by_grid.path)
    # a wider inflation on the costmap closes the gap: the radius is honoured, not ignored
    with pytest.raises(NoPathError):
        planner.plan(costmap_from_grid(grid, CostmapConfig(inflation_radius_m=0.3)), s, g)
    with pytest.raises(TypeError, match="Costmap"):
        planner.plan(v, s, g)  # a bare array is neither a grid nor a costmap


def test_gradient_keeps_clearance() -> None:
    v = np.zeros((30, 60), dtype=int)
    v[:18, 30] = 100  # a wall with a gap above it: the plain path hugs the wall end
    grid = OccupancyGrid.from_array(v, 0.05)
    s, g = (0.5, 0.3), (2.5, 0.3)
    plain = AStarPlanner().plan(grid, s, g)
    cm = costmap_from_grid(grid, CostmapConfig(gradient_radius_m=0.4, gradient_weight=5.0))
    grad = AStarPlanner().plan(cm, s, g)
    dmin = [float(cm.dist_m[tuple(cm.world_to_cell(p.path[1:-1]).T)].min()) for p in (plain, grad)]
    assert dmin[1] > dmin[0]
    assert grad.cost_m >= plain.cost_m


def test_queue_overflow_is_reported_and_the_safe_bound_solves() -> None:
    from navgym.planners.grid_search import SearchStatus, grid_search

    free = np.ones((30, 30), dtype=bool)
    free[5:25, 15] = False
    pen = np.zeros((0, 0))
    for use_h in (True, False):
        args = (free, pen, 1.0, 2, 2, 27, 27, 0.05, use_h, 0)
        assert grid_search(*args, 0).status is SearchStatus.OVERFLOW
        status, cost, _, cells = grid_search(*args, 8)
        assert status is SearchStatus.FOUND
        assert cost == pytest.approx(reference_cost(free, None, 1.0, 0.05, (2, 2), (27, 27)))
        np.testing.assert_array_equal(cells[[0, -1]], [[2, 2], [27, 27]])


@pytest.mark.parametrize(
    ("cells", "err", "match"),
    [
        ((-1, 2, 27, 27), OutOfMapError, r"start cell \(row -1, col 2\).*30 x 30"),
        ((2, 30, 27, 27), OutOfMapError, r"start cell \(row 2, col 30\)"),
        ((2, 2, 30, 0), OutOfMapError, r"goal cell \(row 30, col 0\)"),
        ((2, 2, 27, -5), OutOfMapError, r"goal cell \(row 27, col -5\)"),
        ((10, 15, 27, 27), StartOccupiedError, r"start cell \(row 10, col 15\) is not free"),
        ((2, 2, 10, 15), GoalOccupiedError, r"goal cell \(row 10, col 15\) is not free"),
    ],
)
def test_kernel_entry_checks_cells(cells: tuple[int, int, int, int], err: type, match: str) -> None:
    """The public search function checks start/goal cells before the unchecked kernel indexes with them
    (an out-of-range start used to write outside the arrays)."""
    from navgym.planners.grid_search import SearchStatus, grid_search

    free = np.ones((30, 30), dtype=bool)
    free[5:25, 15] = False
    for use_h in (True, False):
        with pytest.raises(err, match=match):
            grid_search(free, None, 1.0, *cells, 0.05, use_h, 0)
    assert grid_search(free, None, 1.0, 0, 0, 29, 29, 0.05, True, 0).status is SearchStatus.FOUND  # corners are in
    with pytest.raises(ValueError, match="res"):
        grid_search(free, None, 1.0, 0, 0, 29, 29, 0.0, True, 0)
    with pytest.raises(ValueError, match="max_expansions"):
        grid_search(free, None, 1.0, 0, 0, 29, 29, 0.05, True, -1)


def test_comparison_harness_smoke(tmp_path) -> None:
    from scipy import ndimage

    from navgym.eval.planner_compare import compare, random_obstacle_grid, sample_pairs

    rng = np.random.default_rng(5)
    grid = random_obstacle_grid(rng, 0.2)
    assert (grid.to_ros() == 100).mean() >= 0.2
    cm = AStarPlanner().costmap(grid)
    labels, _ = ndimage.label(cm.free)
    for s, g in sample_pairs(grid, rng, 20, min_distance_m=1.5):
        rs, rg = cm.world_to_cell(s), cm.world_to_cell(g)
        assert labels[tuple(rs)] == labels[tuple(rg)] != 0 and np.hypot(*(g - s)) >= 1.5
    rows = compare(tmp_path, pairs=3, seed=0, progress=False)
    assert {p.name for p in tmp_path.iterdir()} >= {"planners.md", "planners.csv", "planners.png"}
    assert len(rows) == 4 * 3  # 4 map families x 3 planners
    for r in rows:
        assert r["pairs"] == 3 and 0.0 <= r["success_rate"] <= 1.0
        if r["planner"] == "A*":
            assert r["length_ratio_to_astar"] == 1.0


def _same_plan(a, b) -> None:
    assert a.cost_m == b.cost_m and a.expanded == b.expanded
    np.testing.assert_array_equal(a.path, b.path)


def test_reused_workspace_matches_fresh_planners() -> None:
    """One planner across grids of different shapes, a busy workspace (another thread holding it), the
    overflow rerun and a pickled copy all give the plan of a fresh planner."""
    import pickle

    grids = [random_problem(seed, 0.2, 0.0)[1] for seed in (3, 4, 3)]
    cfg = CostmapConfig(inflation_radius_m=0.0)
    for cls in (AStarPlanner, DijkstraPlanner):
        reused = cls()
        for grid in grids + grids[::-1]:
            cm = costmap_from_grid(grid, cfg)
            free = np.argwhere(cm.free)
            s, g = cm.cell_to_world(free[0]), cm.cell_to_world(free[-1])
            try:
                want = cls().plan(cm, s, g)
            except NoPathError:
                with pytest.raises(NoPathError):
                    reused.plan(cm, s, g)
                continue
            _same_plan(reused.plan(cm, s, g), want)
            assert reused._ws is not None and reused._ws.shape == cm.shape
            with reused._ws_lock:  # as if another thread were searching with the workspace
                _same_plan(reused.plan(cm, s, g), want)
            tight = cls()
            tight.queue_factor = 0  # every first attempt overflows: the rerun with the safe bound answers
            _same_plan(tight.plan(cm, s, g), want)
            assert tight._ws is not None and tight._ws.queue_factor == 8
            _same_plan(pickle.loads(pickle.dumps(reused)).plan(cm, s, g), want)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), weight=st.sampled_from([20.0, 300.0]))
def test_steep_gradient_widens_buckets_and_stays_optimal(seed: int, weight: float) -> None:
    """Large gradient weights make a step span more buckets than the ring holds at the default width, so the
    bucket width grows: costs still match csgraph and A* still expands no more than Dijkstra."""
    rng, grid = random_problem(seed, 0.15, 0.0)
    cm = costmap_from_grid(grid, CostmapConfig(inflation_radius_m=0.05, gradient_radius_m=0.25, gradient_weight=weight))
    astar, dijk = AStarPlanner(), DijkstraPlanner()
    free_cells = np.argwhere(cm.free)
    assume(len(free_cells) >= 2 and cm.penalty is not None and cm.penalty.max() > 0)
    s_rc, g_rc = (tuple(free_cells[rng.integers(len(free_cells))]) for _ in range(2))
    ref = reference_cost(cm.free, cm.penalty, weight, cm.resolution_m, s_rc, g_rc)
    assume(np.isfinite(ref))
    s, g = cm.cell_to_world(np.array(s_rc)), cm.cell_to_world(np.array(g_rc))
    a, d = astar.plan(cm, s, g), dijk.plan(cm, s, g)
    assert a.cost_m == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert d.cost_m == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert a.expanded <= d.expanded
    for res in (a, d):
        assert path_graph_cost(cm, res.path) == pytest.approx(res.cost_m, rel=1e-9, abs=1e-12)

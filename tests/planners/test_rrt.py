"""RRT (Algorithm 3), RRT* and RRT-Connect: reproducible per seed, the compiled loops grow the Python
reference's tree, every edge collision-free, exact endpoints, success rate on seeded random maps, typed
failures."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.eval.planner_compare import DENSITIES, random_obstacle_grid, sample_pairs
from navgym.planners import (
    AStarPlanner,
    BudgetExhaustedError,
    NoPathError,
    PlanningError,
    RRTPlanner,
    StartOccupiedError,
    path_length,
)
from navgym.slam.grid import OccupancyGrid
from tests.planners.test_paths import polyline_free_reference


def problem(seed: int, density: float):
    rng = np.random.default_rng(seed)
    grid = random_obstacle_grid(rng, density)  # the comparison's 100 x 100 maps at 0.05 m
    ((s, g),) = sample_pairs(grid, rng, 1, min_distance_m=1.0)
    return grid, s, g


def solved_on_random_maps(planner_cls: type, first_seed: int) -> tuple[int, int]:
    """(solved, tried): ``planner_cls(seed=k)`` on the maps ``problem(first_seed + k, density)``, 20 per density."""
    ok = total = 0
    for density in DENSITIES:
        for k in range(20):
            grid, s, g = problem(first_seed + k, density)
            total += 1
            try:
                planner_cls(seed=k).plan(grid, s, g)
                ok += 1
            except BudgetExhaustedError:
                pass
    return ok, total


def walled_box() -> OccupancyGrid:
    """30 x 30 cells at 0.05 m, free but for a closed square wall (rows/cols 10..20) enclosing cells 11..19."""
    v = np.zeros((30, 30), dtype=int)
    v[10:21, 10] = v[10:21, 20] = v[10, 10:21] = v[20, 10:21] = 100
    return OccupancyGrid.from_array(v, 0.05)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from(DENSITIES), smooth=st.booleans())
def test_paths_free_exact_endpoints_and_reproducible(seed: int, density: float, smooth: bool) -> None:
    grid, s, g = problem(seed, density)
    planner = RRTPlanner(seed=seed % 1000, smooth=smooth)
    cm = planner.costmap(grid)
    try:
        res = planner.plan(grid, s, g)
    except BudgetExhaustedError:
        # RRT is only probabilistically complete: a hard map may exhaust the budget (the >= 95 % success
        # rate is checked separately). The failure must still be reproducible for the seed.
        with pytest.raises(BudgetExhaustedError):
            RRTPlanner(seed=seed % 1000, smooth=smooth).plan(grid, s, g)
        return
    again = RRTPlanner(seed=seed % 1000, smooth=smooth).plan(grid, s, g)
    np.testing.assert_array_equal(res.path, again.path)  # same seed, same path
    np.testing.assert_array_equal(res.raw_path, again.raw_path)
    for p in (res.path, res.raw_path):
        np.testing.assert_array_equal(p[0], s)
        np.testing.assert_array_equal(p[-1], g)
        assert polyline_free_reference(cm.free, p, cm.resolution_m, cm.origin_xy)
    steps = np.linalg.norm(np.diff(res.raw_path, axis=0), axis=1)
    cfg = planner.config
    assert np.all(steps[:-1] <= cfg.step_m + 1e-12)  # fixed steer step (eq. 5.2)
    assert steps[-1] < cfg.goal_tolerance_m  # the exact goal connection
    assert res.raw_cost_m == pytest.approx(path_length(res.raw_path))
    assert res.cost_m == pytest.approx(path_length(res.path))
    assert res.cost_m <= res.raw_cost_m + 1e-12  # shortcuts never lengthen the path
    if not smooth:
        np.testing.assert_array_equal(res.path, res.raw_path)
    # no collision-free polyline can beat the straight line; A* on the same costmap is an upper bound
    # for the optimum only up to grid effects, so compare with the straight-line distance
    assert res.cost_m >= np.hypot(*(g - s)) - 1e-12


def test_different_seeds_differ() -> None:
    grid, s, g = problem(3, 0.15)
    a, b = RRTPlanner(seed=1).plan(grid, s, g), RRTPlanner(seed=2).plan(grid, s, g)
    assert not np.array_equal(a.raw_path, b.raw_path)
    rng_path = RRTPlanner().plan(grid, s, g, rng=np.random.default_rng(1)).raw_path
    np.testing.assert_array_equal(rng_path, a.raw_path)


def test_success_rate_on_random_maps() -> None:
    ok, total = solved_on_random_maps(RRTPlanner, 1000)
    assert ok / total >= 0.95, f"RRT solved {ok}/{total}"


def test_typed_failures() -> None:
    grid = walled_box()
    with pytest.raises(NoPathError, match="different free regions"):
        RRTPlanner().plan(grid, (0.1, 0.1), (0.775, 0.775))
    with pytest.raises(StartOccupiedError, match=r"\(0\.525, 0\.525\)"):
        RRTPlanner().plan(grid, (0.525, 0.525), (0.1, 0.1))
    with pytest.raises(BudgetExhaustedError, match="max_iterations=3"):
        RRTPlanner(max_iterations=3).plan(grid, (0.1, 0.1), (1.4, 1.4))
    with pytest.raises(ValueError, match="goal_bias"):
        RRTPlanner(goal_bias=1.0)
    with pytest.raises(ValueError, match="step_m"):
        RRTPlanner(step_m=0.0)
    assert issubclass(BudgetExhaustedError, PlanningError)


def test_close_goal_connects_directly() -> None:
    grid = OccupancyGrid.from_array(np.zeros((20, 20), dtype=int), 0.05)
    res = RRTPlanner().plan(grid, (0.3, 0.3), (0.4, 0.35, 1.0))
    assert res.expanded == 2 and len(res.path) == 2
    astar = AStarPlanner().plan(grid, (0.325, 0.325), (0.925, 0.325))
    rrt = RRTPlanner().plan(grid, (0.325, 0.325), (0.925, 0.325))
    assert rrt.cost_m == pytest.approx(0.6) and astar.cost_m == pytest.approx(0.6)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from(DENSITIES))
def test_rrt_star_never_worse_than_rrt_for_the_same_seed(seed: int, density: float) -> None:
    """Same samples, same nearest/steer, so the same nodes; choose-parent and rewiring only lower costs."""
    from navgym.planners import RRTStarPlanner

    grid, s, g = problem(seed, density)
    plain = RRTPlanner(seed=seed % 97, smooth=False).plan(grid, s, g)
    star_planner = RRTStarPlanner(seed=seed % 97, smooth=False, refine_iterations=0)
    star = star_planner.plan(grid, s, g)
    assert star.raw_cost_m <= plain.raw_cost_m + 1e-9
    assert star.expanded == plain.expanded  # it stops at the same iteration
    refined = RRTStarPlanner(seed=seed % 97, refine_iterations=300).plan(grid, s, g)
    assert refined.raw_cost_m <= star.raw_cost_m + 1e-9
    cm = star_planner.costmap(grid)
    for p in (star.raw_path, refined.raw_path, refined.path):
        np.testing.assert_array_equal(p[[0, -1]], [s, g])
        assert polyline_free_reference(cm.free, p, cm.resolution_m, cm.origin_xy)
    np.testing.assert_array_equal(
        refined.path, RRTStarPlanner(seed=seed % 97, refine_iterations=300).plan(grid, s, g).path
    )


# ------------------------------------------------------------------ compiled loops vs the Python reference
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from(DENSITIES), star=st.booleans())
def test_compiled_rrt_grows_the_reference_tree(seed: int, density: float, star: bool) -> None:
    """Same seed, same draws: the compiled RRT / RRT* (bucket-grid nearest neighbour, linked-list rewiring)
    grows exactly the tree of the plain-Python reference (linear scan, Python lists)."""
    from navgym.planners import RRTStarPlanner
    from navgym.planners.rrt_reference import rrt_reference

    grid, s, g = problem(seed, density)
    kw = {"rewire_radius_m": 0.5, "refine_iterations": 200} if star else {}
    planner = (RRTStarPlanner if star else RRTPlanner)(seed=seed % 1000, smooth=False, max_iterations=3000, **kw)
    cm = planner.costmap(grid)
    cfg = planner.config
    nodes, parent, cost, links = rrt_reference(
        cm,
        s,
        g,
        np.random.default_rng(seed % 1000),
        step_m=cfg.step_m,
        goal_tolerance_m=cfg.goal_tolerance_m,
        max_iterations=cfg.max_iterations,
        goal_bias=cfg.goal_bias,
        rewire_radius_m=planner.rewire_radius_m,
        refine_iterations=planner.refine_iterations,
    )
    if not links:
        with pytest.raises(BudgetExhaustedError):
            planner.plan(cm, s, g)
        return
    res = planner.plan(cm, s, g)
    assert res.expanded == len(nodes) + 1
    last = min(links, key=lambda i: cost[i] + float(np.sqrt(((nodes[i] - g) ** 2).sum())))
    chain = [last]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    want = np.vstack([nodes[chain[::-1]], g])
    np.testing.assert_array_equal(res.raw_path, want)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from(DENSITIES), smooth=st.booleans())
def test_rrt_connect_matches_reference_free_and_reproducible(seed: int, density: float, smooth: bool) -> None:
    from navgym.planners import RRTConnectPlanner
    from navgym.planners.rrt import connect_path
    from navgym.planners.rrt_reference import rrt_connect_reference

    grid, s, g = problem(seed, density)
    planner = RRTConnectPlanner(seed=seed % 1000, smooth=smooth, max_iterations=3000)
    cm = planner.costmap(grid)
    ref = rrt_connect_reference(cm, s, g, np.random.default_rng(seed % 1000), step_m=0.25, max_iterations=3000)
    if ref is None:
        with pytest.raises(BudgetExhaustedError):
            planner.plan(cm, s, g)
        return
    na, pa, nb, pb, ja, jb = ref
    res = planner.plan(cm, s, g)
    want = connect_path(np.array(na), np.array(pa), ja, np.array(nb), np.array(pb), jb)
    np.testing.assert_array_equal(res.raw_path, want)
    assert res.expanded == len(na) + len(nb)
    again = RRTConnectPlanner(seed=seed % 1000, smooth=smooth, max_iterations=3000).plan(grid, s, g)
    np.testing.assert_array_equal(res.path, again.path)
    for p in (res.path, res.raw_path):
        np.testing.assert_array_equal(p[[0, -1]], [s, g])
        assert polyline_free_reference(cm.free, p, cm.resolution_m, cm.origin_xy)
    steps = np.linalg.norm(np.diff(res.raw_path, axis=0), axis=1)
    assert np.all(steps <= planner.config.step_m + 1e-12)  # every tree edge is one extend (eq. 5.2)
    assert res.cost_m <= res.raw_cost_m + 1e-12
    assert res.cost_m >= np.hypot(*(g - s)) - 1e-12


def test_rrt_connect_success_rate_and_typed_failures() -> None:
    from navgym.planners import RRTConnectPlanner

    ok, total = solved_on_random_maps(RRTConnectPlanner, 2000)
    assert ok == total, f"RRT-Connect solved {ok}/{total}"
    grid = walled_box()
    with pytest.raises(NoPathError, match="different free regions"):
        RRTConnectPlanner().plan(grid, (0.1, 0.1), (0.775, 0.775))
    with pytest.raises(BudgetExhaustedError, match="max_iterations=1"):
        RRTConnectPlanner(max_iterations=1).plan(grid, (0.1, 0.1), (1.4, 1.4))
    res = RRTConnectPlanner().plan(grid, (0.1, 0.1), (0.2, 0.15))  # within one step: direct
    assert res.expanded == 3 and len(res.raw_path) == 2


def test_nearest_neighbour_grid_equals_a_linear_scan() -> None:
    """The bucket-grid nearest neighbour returns the linear argmin (lowest index on ties), for sparse and
    dense trees and queries anywhere in the map."""
    from navgym.planners.rrt_kernels import _insert, nearest

    rng = np.random.default_rng(0)
    for n, bin_m in ((1, 0.25), (5, 0.25), (60, 0.1), (3000, 0.25), (3000, 0.05)):
        nodes = rng.random((n, 2)) * [4.0, 3.0]
        nodes[n // 2] = nodes[0]  # a duplicate: ties go to the lower index
        nbx, nby = int(np.ceil(4.0 / bin_m)), int(np.ceil(3.0 / bin_m))
        bins = (0.0, 0.0, bin_m, 1.0 / bin_m, nbx, nby)
        head = np.full(nbx * nby, -1, dtype=np.int32)
        nxt = np.empty(n, dtype=np.int32)
        for i in range(n):
            _insert(nodes, i, head, nxt, bins)
        for q in np.vstack([rng.random((200, 2)) * [4.0, 3.0], nodes[:3]]):
            i, d2 = nearest(nodes, n, q[0], q[1], head, nxt, bins)
            dd = ((nodes - q) ** 2).sum(axis=1)
            assert i == int(np.argmin(dd)) and d2 == dd[i]

"""Peers for ``bench_planners`` (not a benchmark itself: ``__main__`` runs ``bench_*`` only): maps, the
scipy csgraph graph and the OMPL adapter. Peers are optional (the ``bench`` extra); ``bench_planners``
reports a missing one and skips it."""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix

from navgym.planners import Costmap, path_length
from navgym.planners.paths import segment_free_cells


def s_maze(size: int, wall_cells: int = 4) -> NDArray[np.int8]:
    """An S-shaped maze (ROS values 0 / 100): a border wall and two horizontal walls at a third and two thirds
    of the height, the lower open at the right end, the upper at the left, each gap a fifth of the width."""
    v = np.zeros((size, size), dtype=np.int8)
    v[[0, -1], :] = v[:, [0, -1]] = 100
    gap = size // 5
    for k, r in enumerate((size // 3, 2 * size // 3)):
        v[r : r + wall_cells, :] = 100
        cols = slice(size - 1 - gap, size - 1) if k == 0 else slice(1, 1 + gap)
        v[r : r + wall_cells, cols] = 0
    return v


def csgraph_of(free: NDArray[np.bool_], res: float) -> csr_matrix:
    """The planners' graph: 8-connected free cells, step res or sqrt(2) res, diagonals only past two free side
    cells (no corner cutting)."""
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        if dr and dc:
            a &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        src = idx[r0:r1, c0:c1][a]
        dst = idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a]
        step = res * math.hypot(dr, dc)
        rows += [src, dst]
        cols += [dst, src]
        wts += [np.full(len(src), step)] * 2
    return csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))


def octile_length(cells: NDArray[np.integer], res: float) -> float:
    d = np.abs(np.diff(np.asarray(cells), axis=0))
    return float(res * np.sum(np.hypot(d[:, 0], d[:, 1])))


def corner_cuts(free: NDArray[np.bool_], cells: NDArray[np.integer]) -> int:
    """Diagonal steps of a cell path that pass a blocked side cell."""
    c = np.asarray(cells)
    n = 0
    for (r0, c0), (r1, c1) in itertools.pairwise(c):
        if r0 != r1 and c0 != c1 and not (free[r0, c1] and free[r1, c0]):
            n += 1
    return n


_OMPL_SEEDED: list[bool] = []


class OMPLAdapter:
    """OMPL RRT / RRT-Connect on the costmap. The Python bindings take validity checks only as Python
    callables, so OMPL gets the fastest form they allow: a Python state check that is one array lookup, and
    a MotionValidator subclass whose ``checkMotion`` runs navgym's compiled cell-exact edge check (one Python
    call per edge instead of one per interpolated state)."""

    def __init__(self, cm: Costmap) -> None:
        from ompl import base as ob
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_NONE)
        if not _OMPL_SEEDED:  # OMPL's RNGs take one process-wide seed, before the first one is built
            ou.RNG.setSeed(1)
            _OMPL_SEEDED.append(True)
        self.ob = ob
        x0, x1, y0, y1 = cm.extent_m
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, x0)
        bounds.setHigh(0, x1 - 1e-9)
        bounds.setLow(1, y0)
        bounds.setHigh(1, y1 - 1e-9)
        space.setBounds(bounds)
        self.space = space
        si = ob.SpaceInformation(space)
        free, ox, oy, res = cm.free, cm.origin_xy[0], cm.origin_xy[1], cm.resolution_m
        h, w = free.shape

        def valid(s: Any) -> bool:
            r, c = int((s[1] - oy) / res), int((s[0] - ox) / res)
            return bool(0 <= r < h and 0 <= c < w and free[r, c])

        class EdgeValidator(ob.MotionValidator):  # type: ignore[misc, name-defined]
            def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:  # OMPL's method name
                return bool(segment_free_cells(free, s1[0], s1[1], s2[0], s2[1], ox, oy, res))

        si.setStateValidityChecker(valid)
        self._mv = EdgeValidator(si)
        si.setMotionValidator(self._mv)
        si.setup()
        self.si = si

    def _state(self, xy: NDArray[np.float64]) -> Any:
        s = self.space.allocState()
        s[0], s[1] = float(xy[0]), float(xy[1])
        return s

    def plan(self, kind: str, start: Any, goal: Any, step_m: float, goal_bias: float, tol_m: float, limit_s: float):
        """(solved, solve time [s], raw length, smoothed length); the time is ``solve`` only."""
        from ompl import geometric as og

        ob = self.ob
        pdef = ob.ProblemDefinition(self.si)
        pdef.setStartAndGoalStates(self._state(start), self._state(goal), tol_m)
        if kind == "RRT":
            planner = og.RRT(self.si)
            planner.setGoalBias(goal_bias)
        else:
            planner = og.RRTConnect(self.si)
        planner.setRange(step_m)
        planner.setProblemDefinition(pdef)
        planner.setup()
        t0 = time.perf_counter()
        planner.solve(limit_s)
        dt = time.perf_counter() - t0
        if not pdef.hasExactSolution():
            return False, dt, math.nan, math.nan
        path = pdef.getSolutionPath()
        pts = np.array([[s[0], s[1]] for s in path.getStates()])
        raw = path_length(pts)
        og.PathSimplifier(self.si).simplifyMax(path)
        pts = np.array([[s[0], s[1]] for s in path.getStates()])
        return True, dt, raw, path_length(pts)

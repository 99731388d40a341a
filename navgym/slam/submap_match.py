"""Scan-to-submap matching over a wide window: a two-level (coarse-to-fine) correlative search.

A loop closure has to find a pose that is off by what the odometry drifted over a whole loop (a metre, tens
of degrees), far outside the front-end's window. Searching that window on the 5 cm grid costs the product
of the window sizes over the fine steps; Olson (ICRA 2009, "Real-time correlative scan matching", section
III-D) searches a low-resolution map first, where each coarse cell holds the best score of the fine cells
it covers, and then only the neighbourhood of the coarse winner on the fine map. Here the coarse map is the
fine occupancy grid max-pooled by ``factor`` (a coarse cell is occupied when any of its fine cells is, and
observed when any is), matched with :func:`navgym.slam.scan_match.match_scan` over the wide window with the
sensor sigma widened to the coarse cell; the fine stage is the ordinary matcher over a window of two coarse
cells and a few coarse rotation steps around that pose. (Olson's exhaustive branch-and-bound, which makes the
coarse level an exact bound, is not done: the coarse winner is taken as it is, and a wrong one is caught by
the acceptance checks and by the robust pose graph.)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.geometry import FloatArray
from navgym.slam.grid import OccupancyGrid
from navgym.slam.scan_match import MatchMap, MatchResult, ScanMatchConfig, match_scan

__all__ = ["SubmapMatch", "match_submap", "pooled_grid"]


def pooled_grid(grid: OccupancyGrid, factor: int) -> OccupancyGrid:
    """``grid`` at ``factor`` x its cell size: each coarse cell takes the largest log-odds of its observed fine
    cells (occupied if any is), observed if any is; the fine grid is padded with unknown to a multiple."""
    if not (isinstance(factor, int) and factor >= 1):
        raise ValueError(f"factor must be an int >= 1, got {factor!r}")
    h, w = grid.log_odds.shape
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    lo = np.full((hp, wp), -np.inf)
    obs = np.zeros((hp, wp), dtype=bool)
    lo[:h, :w] = np.where(grid.observed, grid.log_odds, -np.inf)
    obs[:h, :w] = grid.observed
    lo_c = lo.reshape(hp // factor, factor, wp // factor, factor).max(axis=(1, 3))
    obs_c: NDArray[np.bool_] = np.asarray(obs.reshape(hp // factor, factor, wp // factor, factor).any(axis=(1, 3)))
    out = grid.copy()
    out.resolution_m = grid.resolution_m * factor
    out.log_odds = np.where(obs_c, lo_c, 0.0)
    out.observed = obs_c
    return out


@dataclass(frozen=True, slots=True)
class SubmapMatch:
    """The fine match (``fine``, what to use) and the coarse one it started from."""

    fine: MatchResult
    coarse: MatchResult


def match_submap(
    grid: OccupancyGrid,
    points: FloatArray,
    prior_pose: FloatArray,
    config: ScanMatchConfig,
    *,
    window_xy_m: float,
    window_theta_rad: float,
    factor: int = 2,
) -> SubmapMatch:
    """Match robot-frame ``points`` (N, 2) to ``grid`` (a submap) within +-``window_xy_m`` and
    +-``window_theta_rad`` of ``prior_pose``: coarse lattice on the pooled grid, then the fine matcher."""
    if not (math.isfinite(window_xy_m) and window_xy_m > 0 and math.isfinite(window_theta_rad)):
        raise ValueError(f"window_xy_m must be finite and > 0, got {window_xy_m}")
    if not 0 < window_theta_rad < math.pi:
        raise ValueError(f"window_theta_rad must be in (0, pi), got {window_theta_rad}")
    coarse_grid = pooled_grid(grid, factor)
    res_c = coarse_grid.resolution_m
    cfg_c = dataclasses.replace(
        config, sigma_m=max(config.sigma_m, res_c), window_xy_m=window_xy_m, window_theta_rad=window_theta_rad
    )
    coarse = match_scan(MatchMap(coarse_grid, cfg_c), points, prior_pose)
    if not np.all(np.isfinite(coarse.pose)):
        return SubmapMatch(coarse, coarse)
    pts = np.asarray(points, dtype=np.float64)
    r = np.hypot(pts[:, 0], pts[:, 1]) if len(pts) else np.array([1.0])
    r_ref = max(float(np.percentile(r, 90)), res_c)
    fine_theta = min(max(3.0 * res_c / r_ref, math.radians(1.0)), window_theta_rad)  # a few coarse steps
    cfg_f = dataclasses.replace(config, window_xy_m=2.0 * res_c, window_theta_rad=fine_theta)
    fine = match_scan(MatchMap(grid, cfg_f), points, coarse.pose)
    return SubmapMatch(fine, coarse)

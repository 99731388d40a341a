"""Mapping speed: landmark extraction per scan and occupancy-grid update per 360-beam scan.

Landmark extraction is timed on the scan at the default start and as the mean over scans from 100
random free poses in turtlebot3_world (LDS-01 noise); target 1 ms per scan (issue 4: the SLAM wrapper
should cost no more than the PyBullet step, ~2 ms).

Baseline measured in the same run: a per-beam Python loop over the scalar Amanatides-Woo walk
(``traverse_segment_reference``) with the same update rule, so the ratio shows what vectorising buys.
"""

from __future__ import annotations

import numpy as np

from benchmarks._setup import random_free_scans
from benchmarks._timing import time_per_call
from navgym.constants import SCAN_OFFSET_X_M
from navgym.geometry import se2_compose
from navgym.robot.sensor_models import LidarConfig, lidar_measure
from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.landmarks import extract_landmarks
from navgym.slam.raycast import traverse_segment_reference
from navgym.worlds import make_world


def _loop_update(grid: OccupancyGrid, pose: np.ndarray, scan: np.ndarray, valid: np.ndarray) -> None:
    """Baseline: one scalar DDA per beam, same update rule (returned beams only, for brevity)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    sensor = pose[:2] + np.array([c * SCAN_OFFSET_X_M, s * SCAN_OFFSET_X_M])
    free: set[tuple[int, int]] = set()
    occ: set[tuple[int, int]] = set()
    for i in np.flatnonzero(valid):
        a = pose[2] + np.deg2rad(i)
        end = sensor + scan[i] * np.array([np.cos(a), np.sin(a)])
        cells = traverse_segment_reference(tuple(sensor), tuple(end), grid.origin_xy, grid.resolution_m)
        free.update(cells[:-1])
        occ.add(cells[-1])
    h, w = grid.shape
    f = [rc for rc in free - occ if 0 <= rc[0] < h and 0 <= rc[1] < w]
    o = [rc for rc in occ if 0 <= rc[0] < h and 0 <= rc[1] < w]
    cfg = grid.config
    if f:
        r, cc = np.array(f).T
        grid.log_odds[r, cc] = np.clip(grid.log_odds[r, cc] + cfg.l_free_logodds, cfg.l_min_logodds, cfg.l_max_logodds)
        grid.observed[r, cc] = True
    if o:
        r, cc = np.array(o).T
        grid.log_odds[r, cc] = np.clip(grid.log_odds[r, cc] + cfg.l_occ_logodds, cfg.l_min_logodds, cfg.l_max_logodds)
        grid.observed[r, cc] = True


def main() -> None:
    world = make_world("turtlebot3_world")
    lc = LidarConfig()
    rng = np.random.default_rng(0)
    pose = np.array([-2.0, -0.5, 0.0])
    sp = se2_compose(pose, np.array([SCAN_OFFSET_X_M, 0.0, 0.0]))
    scan, valid = lidar_measure(world.ray_cast(sp[:2], sp[2] + lc.angles_rad, lc.max_range_m), rng, lc)
    all_valid = np.full(360, 3.5), np.ones(360, bool)  # worst case: every beam traced to max range

    t_lm = time_per_call(lambda: extract_landmarks(scan, valid), min_time_s=0.5)
    n_det = len(extract_landmarks(scan, valid))
    many = [(r, v) for _, r, v in random_free_scans(world, lc, 100, rng)]
    t_many = time_per_call(lambda: [extract_landmarks(s, v) for s, v in many], min_time_s=0.5, repeats=3) / len(many)
    det_many = sum(len(extract_landmarks(s, v)) for s, v in many) / len(many)
    size = 384 * 0.05  # the TurtleBot3 map: 384 x 384 cells at 0.05 m
    grids = {t: OccupancyGrid(size, size, 0.05, (-9.6, -9.6), GridConfig(traversal=t)) for t in ("numba", "numpy")}
    t_grid = {t: time_per_call(lambda g=g: g.update(pose, scan, valid), 0.5) for t, g in grids.items()}
    t_grid_max = {t: time_per_call(lambda g=g: g.update(pose, *all_valid), 0.5) for t, g in grids.items()}
    grid = grids["numpy"]
    t_loop = time_per_call(lambda: _loop_update(grid, pose, scan, valid), min_time_s=0.5, repeats=3)

    print("| operation | time per scan [ms] | target [ms] | ratio to loop baseline |")
    print("|---|---:|---:|---:|")
    print(f"| landmark extraction (turtlebot3_world scan at the start, {n_det} pillars) | {1e3 * t_lm:.3f} | 1.0 | - |")
    print(
        f"| landmark extraction, mean over {len(many)} random turtlebot3_world poses ({det_many:.1f} pillars/scan) "
        f"| {1e3 * t_many:.3f} | 1.0 | - |"
    )
    for t in grids:
        print(
            f"| grid update ({t}), 360 beams, 384x384 @ 0.05 m, turtlebot3_world scan | {1e3 * t_grid[t]:.3f} | 1.0 "
            f"| {t_grid[t] / t_loop:.3f} |"
        )
        print(f"| grid update ({t}), 360 beams all at 3.5 m (worst case) | {1e3 * t_grid_max[t]:.3f} | 1.0 | - |")
    print(f"| baseline: per-beam Python loop, scalar DDA | {1e3 * t_loop:.3f} | - | 1.000 |")


if __name__ == "__main__":
    main()

"""Scan-matching path speed (issue 11): de-skew, scan-to-map match, pose updates, against the PyBullet step.

Map: a 384 x 384 grid at 0.05 m (the TurtleBot3 map size) built from 200 LDS-01 scans at random free poses
(true poses). Matches: 200 other random poses, 360 beams, prior = truth + uniform (+-8 cm, +-8 cm, +-3 deg),
default ``ScanMatchConfig``. Table 1, timed in turtlebot3_world; baseline in the same run: one unwrapped
``PyBulletBackend.step`` (0.2 s of physics + the 360-ray scan), the budget the whole estimator must fit in
(target for the match: <= 0.5x of it); and the same coarse lattice scored with vectorised numpy, to show
what the compiled loop buys. Table 2: accuracy and pose NEES in turtlebot3_world with and without its
pillars (for information and for choosing ``sigma_m``; correctness is asserted in tests/slam).

Run: ``.venv/bin/python -m benchmarks scan_match``.
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks._setup import random_free_scans
from benchmarks._timing import time_per_call
from navgym.robot.backend import Twist
from navgym.robot.sensor_models import LidarConfig
from navgym.slam.deskew import beam_times, deskew_scan
from navgym.slam.grid import OccupancyGrid
from navgym.slam.pose_update import heading_anchor, pose_update_inplace, relative_heading_update_inplace
from navgym.slam.scan_kernels import coarse_scores_nb
from navgym.slam.scan_match import MatchMap, match_scan, scan_points
from navgym.slam.stats import chi2_band, pose_error, pose_nees
from navgym.worlds import World, make_world

N_MATCHES = 200


def _numpy_lattice(mmap: MatchMap, pts: np.ndarray, prior: np.ndarray, shifts: np.ndarray, dths: np.ndarray) -> float:
    """The coarse lattice scored with numpy broadcasting (baseline): returns the best score."""
    res, (ox, oy) = mmap.resolution_m, mmap.origin_xy
    h, w = mmap.coarse.shape
    th = prior[2] + dths
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    col = np.floor((prior[0] + c * pts[:, 0] - s * pts[:, 1] - ox) / res).astype(np.int64)  # (A, N)
    row = np.floor((prior[1] + s * pts[:, 0] + c * pts[:, 1] - oy) / res).astype(np.int64)
    cc = col[:, None, None, :] + shifts[None, :, None, None]
    rr = row[:, None, None, :] + shifts[None, None, :, None]
    inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    vals = np.where(inside, mmap.coarse[np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1)], mmap.log_unknown)
    return float(vals.sum(axis=-1).max())


def _pybullet_step_s(world: World) -> float | None:
    try:
        from navgym.sim.backend import PyBulletBackend
    except ImportError:
        return None
    rng = np.random.default_rng(0)
    b = PyBulletBackend(world)
    try:
        b.reset(seed=0)

        def one() -> None:
            f = b.step(Twist(float(rng.uniform(-0.1, 0.22)), float(rng.uniform(-2.0, 2.0))), 0.2)
            if f.collision:
                b.reset()

        return time_per_call(one, min_time_s=1.0, repeats=3)
    finally:
        b.close()


def _true_pose_grid(world: World, lc: LidarConfig, rng: np.random.Generator) -> OccupancyGrid:
    """A 384 x 384 grid at 0.05 m (the TurtleBot3 map size) of ``world`` from 200 scans at true poses."""
    grid = OccupancyGrid(384 * 0.05, 384 * 0.05, 0.05, (-9.6, -9.6))
    for pose, r, v in random_free_scans(world, lc, 200, rng):
        grid.update(pose, r, v)
    return grid


def _matches(world: World, lc: LidarConfig, rng: np.random.Generator) -> tuple[MatchMap, list, list]:
    """The map of ``world`` from 200 scans at true poses, and N_MATCHES (truth, points, prior) with results."""
    mmap = MatchMap(_true_pose_grid(world, lc, rng))
    cases = []
    for pose, r, v in random_free_scans(world, lc, N_MATCHES, rng):
        off = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08), math.radians(rng.uniform(-3, 3))])
        cases.append((pose, scan_points(r, v), pose + off))
    return mmap, cases, [match_scan(mmap, p, q) for _, p, q in cases]


def _quality_line(name: str, cases: list, results: list, sigma_m: float) -> str:
    err = np.array([pose_error(t, m.pose) for (t, _, _), m in zip(cases, results, strict=True)])
    nees = np.array([pose_nees(t, m.pose, m.cov) for (t, _, _), m in zip(cases, results, strict=True)])
    e_xy = np.hypot(err[:, 0], err[:, 1])
    lo, hi = chi2_band(3, len(cases), 0.95)
    return (
        f"| {name} | {sum(m.ok for m in results)}/{len(cases)} | {1e3 * np.median(e_xy):.1f} | {1e3 * e_xy.max():.1f} "
        f"| {math.degrees(np.median(np.abs(err[:, 2]))):.2f} | {math.degrees(np.abs(err[:, 2]).max()):.2f} "
        f"| {nees.mean():.2f} [{lo:.2f}, {hi:.2f}] | {np.median(nees):.2f} | {sigma_m} |"
    )


def main() -> None:
    world = make_world("turtlebot3_world")
    lc = LidarConfig()
    rng = np.random.default_rng(0)
    mmap, cases, results = _matches(world, lc, rng)
    bare = make_world("turtlebot3_world-nopillars")
    _, bare_cases, bare_results = _matches(bare, lc, rng)
    grid = _true_pose_grid(world, lc, rng)
    t_build = time_per_call(lambda: MatchMap(grid), min_time_s=0.5, repeats=3)
    cfg = mmap.config
    n_pts = np.mean([len(p) for _, p, _ in cases])
    t_match = time_per_call(lambda: [match_scan(mmap, p, q) for _, p, q in cases[:50]], repeats=3) / 50
    # the lattice alone, compiled and numpy, on the first case with the matcher's own lattice
    _, pts0, prior0 = cases[0]
    k = math.ceil(cfg.window_xy_m / mmap.resolution_m - 1e-9)
    shifts = np.arange(-k, k + 1, dtype=np.int64)
    r_ref = float(np.sort(np.hypot(pts0[:, 0], pts0[:, 1]))[int(0.9 * (len(pts0) - 1))])
    m = math.ceil(cfg.window_theta_rad / min(mmap.resolution_m / r_ref, cfg.window_theta_rad) - 1e-9)
    dths = np.arange(-m, m + 1) * (cfg.window_theta_rad / m)
    sub = np.ascontiguousarray(pts0[:: max(1, -(-len(pts0) // cfg.coarse_max_points))])
    ox, oy = mmap.origin_xy

    def lattice() -> object:
        return coarse_scores_nb(mmap.coarse, mmap.log_unknown, ox, oy, mmap.resolution_m, sub, prior0, shifts, dths)

    t_lat = time_per_call(lattice)
    t_lat_np = time_per_call(lambda: _numpy_lattice(mmap, sub, prior0, shifts, dths), repeats=3)
    # de-skew of one revolution turning at 1.5 rad/s, 5 odometry samples over it
    _, r0, v0 = random_free_scans(world, lc, 1, rng)[0]
    stamps = np.linspace(0.0, 0.3, 5)
    hist = np.stack([0.1 * stamps, 0.02 * stamps, 1.5 * stamps], axis=1)
    tb = beam_times(0.25)
    t_deskew = time_per_call(lambda: deskew_scan(r0, v0, tb, stamps, hist, 0.25))
    # pose updates on a joint state with 20 landmarks
    n = 3 + 2 * 20
    a = rng.normal(0.0, 0.05, (n, n))
    x0, p0 = rng.normal(0.0, 1.0, n), a @ a.T + 1e-3 * np.eye(n)
    work = np.empty((n, n))
    R = np.diag([1e-4, 1e-4, 1e-5])

    def upd() -> None:
        x, P = x0.copy(), p0.copy()
        pose_update_inplace(x, P, x0[:3] + 0.01, R, work)

    def rel() -> None:
        x, P = x0.copy(), p0.copy()
        relative_heading_update_inplace(x, P, heading_anchor(x, P), 0.01, 1e-5, work)

    t_copy = time_per_call(lambda: (x0.copy(), p0.copy()))
    t_upd = max(time_per_call(upd) - t_copy, 0.0)
    t_rel = max(time_per_call(rel) - t_copy, 0.0)
    t_pyb = _pybullet_step_s(world)

    def ratio(t: float) -> str:
        return "-" if t_pyb is None else f"{t / t_pyb:.3f}"

    print("| operation | time [ms] | ratio to the PyBullet step | target |")
    print("|---|---:|---:|---|")
    pyb = "not available" if t_pyb is None else f"{1e3 * t_pyb:.3f}"
    print(f"| baseline: PyBulletBackend.step (0.2 s, 360-ray scan), turtlebot3_world | {pyb} | 1.000 | - |")
    print(f"| match_scan, {n_pts:.0f} points, 384x384 @ 0.05 m, mean of 50 poses | {1e3 * t_match:.3f} "
          f"| {ratio(t_match)} | <= 0.5 |")  # fmt: skip
    print(f"| - coarse lattice alone ({len(dths)}x{len(shifts)}x{len(shifts)} poses, {len(sub)} points), numba "
          f"| {1e3 * t_lat:.3f} | {ratio(t_lat)} | - |")  # fmt: skip
    print(f"| - the same lattice in vectorised numpy (baseline) | {1e3 * t_lat_np:.3f} | {ratio(t_lat_np)} "
          f"| numba / numpy = {t_lat / t_lat_np:.3f} |")  # fmt: skip
    print(f"| MatchMap build (distance transform of the 384x384 grid) | {1e3 * t_build:.3f} | {ratio(t_build)} "
          "| once per map change |")  # fmt: skip
    print(f"| deskew_scan, 360 beams, 5 odometry samples | {1e3 * t_deskew:.3f} | {ratio(t_deskew)} | - |")
    print(f"| pose_update_inplace, state 3+2x20 | {1e3 * t_upd:.3f} | {ratio(t_upd)} | - |")
    print(f"| relative_heading_update_inplace, state 3+2x20 | {1e3 * t_rel:.3f} | {ratio(t_rel)} | - |")
    print(
        "\nquality (LDS-01 noise, maps from 200 scans at true poses, priors +-8 cm / +-3 deg off; the NEES band "
        "is for independent matches):\n"
    )
    print("| world | ok | position error median [mm] | max [mm] | heading median [deg] | max [deg] "
          "| mean pose NEES (3 expected) [95 % band] | median NEES | sigma_m [m] |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---|---:|---:|")
    print(_quality_line("turtlebot3_world", cases, results, cfg.sigma_m))
    print(_quality_line("turtlebot3_world-nopillars", bare_cases, bare_results, cfg.sigma_m))

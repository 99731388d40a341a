"""EKF-SLAM predict + update time per step vs map size (expect O(N^2): ratio 200/100 about 4, never 8)."""

from __future__ import annotations

import time

import numpy as np

from navgym.slam.ekf import EKFSLAM, EKFConfig
from navgym.slam.ekf_update import measurement_model
from navgym.slam.motion import body_twist, motion_model
from navgym.slam.types import Detection

SIZES = (10, 50, 100, 200)
DETECTIONS_PER_STEP = 5
STEPS = 200
REPEATS = 5
R = np.diag([0.02**2, 0.01**2])


def _setup(n_lm: int, rng: np.random.Generator) -> tuple[EKFSLAM, np.ndarray]:
    side = int(np.ceil(np.sqrt(n_lm)))
    grid = np.array([(i, j) for i in range(side) for j in range(side)][:n_lm], dtype=float)
    lms = (grid - (side - 1) / 2.0) * 0.8 + 0.37  # 0.8 m apart (unambiguous), none on the robot
    slam = EKFSLAM((0.0, 0.0, 0.0), EKFConfig(initial_capacity=n_lm), np.eye(3) * 1e-4)
    dets = [Detection(z=measurement_model(np.zeros(3), lm), R=R) for lm in lms]
    slam.update_known(dets, list(range(n_lm)))
    return slam, lms


def _time_steps(n_lm: int, rng: np.random.Generator) -> float:
    """Best-of-REPEATS mean time [s] of one predict + update(5 detections) step."""
    best = np.inf
    for _ in range(REPEATS):
        slam, lms = _setup(n_lm, rng)
        true = np.zeros(3)
        plan = []
        for k in range(STEPS):
            dphi = np.array([0.3, 0.3]) if k % 20 < 10 else np.array([-0.3, -0.3])
            true = motion_model(true, body_twist(dphi))
            seen = rng.choice(n_lm, DETECTIONS_PER_STEP, replace=False)
            dets = [Detection(z=measurement_model(true, lms[i]) + rng.normal(size=2) * [0.02, 0.01], R=R) for i in seen]
            plan.append((dphi, dets))
        t0 = time.perf_counter()
        for dphi, dets in plan:
            slam.predict_wheels(dphi)
            slam.update(dets)
        best = min(best, (time.perf_counter() - t0) / STEPS)
        if slam.total_associated < 0.95 * STEPS * DETECTIONS_PER_STEP:  # gate 0.99: ~1% dropped
            raise RuntimeError(f"benchmark association failed: {slam.total_associated} associated")
    return best


def main() -> None:
    rng = np.random.default_rng(0)
    times = {n: _time_steps(n, rng) for n in SIZES}
    print(f"EKF-SLAM step = predict + update with {DETECTIONS_PER_STEP} associated detections (best of {REPEATS})\n")
    print("| landmarks N | state dim | time per step [ms] | per detection [us] | ratio to N=100 |")
    print("|---:|---:|---:|---:|---:|")
    for n, t in times.items():
        print(f"| {n} | {3 + 2 * n} | {t * 1e3:.3f} | {t * 1e6 / DETECTIONS_PER_STEP:.1f} | {t / times[100]:.2f} |")
    print(f"\nratio 200/100 = {times[200] / times[100]:.2f} (O(N^2) -> ~4; O(N^3) -> 8)")


if __name__ == "__main__":
    main()

"""Monte-Carlo consistency of EKF-SLAM on the synthetic loop among the 3x3 cylinder grid.

50 seeded runs of 300 steps of 0.2 s (one 1.7-lap loop of radius ~0.55 m, ~6 landmarks in range),
with exactly the noise the filter assumes (tests/slam/synthetic.py). For a consistent filter the
per-step average NEES (3 dof) over the runs lies inside the 95% chi-square band on ~95% of the
steps; likewise the per-step average NIS (2 dof) over all corrections of that step. The NIS test
uses known correspondences: with unknown ones, gating at chi2(0.99) truncates the NIS distribution
(mean ~1.91 instead of 2), which a chi-square band does not describe.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.slam.ekf import EKFConfig
from navgym.slam.motion import MotionNoiseConfig
from navgym.slam.stats import ate_rmse, chi2_band, fraction_inside, pose_nees
from tests.slam.synthetic import run_episode

RUNS = 50
STEPS = 300
START_COV = np.diag([1e-6, 1e-6, 1e-6])  # near-known start; the true start is drawn from it
MIN_FRACTION = 0.9


def _monte_carlo(filter_config: EKFConfig | None = None, known: bool = False) -> dict[str, np.ndarray | float]:
    nees, nis_by_step, ate_slam, ate_odom = [], [[] for _ in range(STEPS)], [], []
    for seed in range(RUNS):
        ep = run_episode(seed, steps=STEPS, filter_config=filter_config, start_cov=START_COV, known=known)
        nees.append(pose_nees(ep.true[1:], ep.est[1:], ep.est_cov[1:]))
        for k, v in enumerate(ep.nis):
            nis_by_step[k].extend(v)
        ate_slam.append(ate_rmse(ep.true, ep.est))
        ate_odom.append(ate_rmse(ep.true, ep.odom))
    steps_with_nis = [v for v in nis_by_step if v]
    counts = np.array([len(v) for v in steps_with_nis])
    nis_bands = np.array([chi2_band(2, int(c)) for c in counts]).T
    return {
        "anees": np.mean(nees, axis=0),
        "nis_mean": np.array([np.mean(v) for v in steps_with_nis]),
        "nis_bands": nis_bands,
        "ate_slam": float(np.mean(ate_slam)),
        "ate_odom": float(np.mean(ate_odom)),
    }


def test_pose_nees_inside_band_and_ate_beats_odometry(record_property: pytest.RecordProperty) -> None:
    mc = _monte_carlo()
    lo, hi = chi2_band(3, RUNS)
    frac = fraction_inside(mc["anees"], (lo, hi))
    ratio = mc["ate_odom"] / mc["ate_slam"]
    record_property("nees_fraction_inside", frac)
    record_property("ate_ratio_odom_over_slam", ratio)
    assert frac >= MIN_FRACTION, f"ANEES inside [{lo:.2f}, {hi:.2f}] on {frac:.1%} of steps"
    assert lo < float(np.mean(mc["anees"])) < hi
    assert ratio >= 5.0, f"ATE SLAM {mc['ate_slam']:.4f} m vs odometry {mc['ate_odom']:.4f} m"


def test_nis_inside_band_known_correspondence(record_property: pytest.RecordProperty) -> None:
    mc = _monte_carlo(known=True)
    frac = fraction_inside(mc["nis_mean"], mc["nis_bands"])
    record_property("nis_fraction_inside", frac)
    assert frac >= MIN_FRACTION, f"average NIS inside its 95% band on {frac:.1%} of steps"
    assert 1.9 < float(np.mean(mc["nis_mean"])) < 2.1


def test_overconfident_process_noise_is_detected(record_property: pytest.RecordProperty) -> None:
    """The same NEES test fails when the filter's Q is 0.1 x the true one (robot noise unchanged)."""
    true = MotionNoiseConfig()
    s = math.sqrt(0.1)  # every variance term of Q scaled by 0.1
    small_q = MotionNoiseConfig(
        true.wheel_noise_frac * s, true.wheel_noise_floor_rad * s, true.wheel_noise_var_per_rad * 0.1
    )
    mc = _monte_carlo(EKFConfig(motion_noise=small_q))
    lo, hi = chi2_band(3, RUNS)
    frac = fraction_inside(mc["anees"], (lo, hi))
    record_property("nees_fraction_inside_q_x0.1", frac)
    assert frac < 0.5, f"over-confident filter still inside the band on {frac:.1%} of steps"
    assert float(np.mean(mc["anees"])) > hi

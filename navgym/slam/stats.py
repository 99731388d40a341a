"""Filter consistency statistics: NEES, NIS, chi-square acceptance bands, ATE (pure numpy + scipy).

For M independent runs of a consistent filter, the average of M NEES (or NIS) values of dimension d
is chi2(M d) / M distributed, so the two-sided acceptance band with probability p is
[chi2.ppf((1-p)/2, M d) / M, chi2.ppf((1+p)/2, M d) / M] (Bar-Shalom, Li & Kirubarajan, ch. 5.4).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from navgym.geometry import FloatArray, wrap_angle

__all__ = ["ate_rmse", "chi2_band", "fraction_inside", "nees", "pose_error", "pose_nees"]


def chi2_band(dof: int, n_samples: int = 1, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the mean of ``n_samples`` chi-square(dof) values."""
    if dof < 1 or n_samples < 1 or not 0.0 < prob < 1.0:
        raise ValueError(f"need dof >= 1, n_samples >= 1, 0 < prob < 1, got {dof}, {n_samples}, {prob}")
    k = dof * n_samples
    return float(chi2.ppf(0.5 * (1.0 - prob), k) / n_samples), float(chi2.ppf(0.5 * (1.0 + prob), k) / n_samples)


def pose_error(true_pose: FloatArray, est_pose: FloatArray) -> FloatArray:
    """true - estimate for (..., 3) poses, heading difference wrapped to (-pi, pi]."""
    e = np.asarray(true_pose, dtype=np.float64) - np.asarray(est_pose, dtype=np.float64)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def nees(err: FloatArray, cov: FloatArray) -> FloatArray:
    """e^T P^-1 e for (..., d) errors and (..., d, d) covariances (solved, not inverted)."""
    e = np.asarray(err, dtype=np.float64)
    sol = np.linalg.solve(np.asarray(cov, dtype=np.float64), e[..., None])[..., 0]
    return np.einsum("...i,...i->...", e, sol)


def pose_nees(true_pose: FloatArray, est_pose: FloatArray, pose_cov: FloatArray) -> FloatArray:
    """Pose NEES (3 dof) with the heading error wrapped."""
    return nees(pose_error(true_pose, est_pose), pose_cov)


def fraction_inside(values: FloatArray, band: tuple[float, float] | FloatArray) -> float:
    """Fraction of ``values`` inside [lo, hi]; band may be per value ((2, T) array)."""
    v = np.asarray(values, dtype=np.float64)
    lo, hi = band[0], band[1]
    return float(np.mean((v >= lo) & (v <= hi)))


def ate_rmse(true_xy: FloatArray, est_xy: FloatArray) -> float:
    """Absolute trajectory error: RMS position error [m] over the trajectory (no alignment: known start)."""
    d = np.asarray(true_xy, dtype=np.float64)[..., :2] - np.asarray(est_xy, dtype=np.float64)[..., :2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1))))

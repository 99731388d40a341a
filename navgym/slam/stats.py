"""Filter statistics, the one copy: NEES/NIS, chi-square bands, rank tolerance, ATE (pure numpy + scipy).

For M independent runs of a consistent filter, the average of M NEES (or NIS) values of dimension d
is chi2(M d) / M distributed, so the two-sided acceptance band with probability p is
[chi2.ppf((1-p)/2, M d) / M, chi2.ppf((1+p)/2, M d) / M] (Bar-Shalom, Li & Kirubarajan, ch. 5.4).

One convention for a singular covariance: a covariance whose smallest eigenvalue is <= ``RANK_TOL``
times its largest (or whose largest is <= 0) has an undefined NEES, reported as NaN. This happens
right after the known start (zero covariance, then one rank-2 wheel-noise step) and would otherwise
report 1e16 for a 0.1 mm modelling error. Callers that need a scalar or nothing (the env's ``info``)
leave NaN values out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from navgym.geometry import FloatArray, wrap_angle

__all__ = [
    "RANK_TOL",
    "ATEResult",
    "align_se2",
    "anees",
    "as_trajectory",
    "ate",
    "ate_rmse",
    "chi2_band",
    "fraction_inside",
    "is_rank_deficient",
    "nees",
    "pose_error",
    "pose_nees",
]

RANK_TOL = 1e-9  # eigenvalues below RANK_TOL x the largest: the covariance is numerically singular


def as_trajectory(a: object, name: str, min_cols: int = 2) -> FloatArray:
    t = np.asarray(a, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] < min_cols or len(t) == 0:
        raise ValueError(f"{name} must be (N, >={min_cols}) with N >= 1, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite")
    return t


# ---------------------------------------------------------------------------------------- chi-square
def chi2_band(dof: int, n_samples: int = 1, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided ``prob`` band of the mean of ``n_samples`` independent chi-square(dof) variables.

    n_samples * mean ~ chi2(n_samples * dof), so the band is chi2.ppf((1 -+ prob) / 2, N dof) / N.
    For Monte-Carlo ANEES (Bar-Shalom) ``n_samples`` is the number of independent runs.
    """
    if int(dof) != dof or int(n_samples) != n_samples or dof < 1 or n_samples < 1:
        raise ValueError(f"dof and n_samples must be integers >= 1, got {dof}, {n_samples}")
    if not 0.0 < prob < 1.0:
        raise ValueError(f"prob must be in (0, 1), got {prob}")
    k = int(n_samples) * int(dof)
    lo = chi2.ppf(0.5 * (1.0 - prob), k) / n_samples
    hi = chi2.ppf(0.5 * (1.0 + prob), k) / n_samples
    return float(lo), float(hi)


def fraction_inside(values: FloatArray, band: tuple[float, float] | FloatArray) -> float:
    """Fraction of ``values`` inside [lo, hi]; band may be per value ((2, T) array)."""
    v = np.asarray(values, dtype=np.float64)
    lo, hi = band[0], band[1]
    return float(np.mean((v >= lo) & (v <= hi)))


def anees(nees_values: FloatArray) -> float:
    """Average NEES (or NIS) over all finite entries; NaN if there are none."""
    v = np.asarray(nees_values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    return float(np.mean(v)) if len(v) else float("nan")


# ---------------------------------------------------------------------------------------- NEES
def is_rank_deficient(cov: FloatArray) -> NDArray[np.bool_]:
    """True where a (..., d, d) covariance is numerically singular (the module's one convention)."""
    p = np.asarray(cov, dtype=np.float64)
    vals = np.linalg.eigvalsh(0.5 * (p + np.swapaxes(p, -1, -2)))
    return ~((vals[..., -1] > 0) & (vals[..., 0] > RANK_TOL * vals[..., -1]))


def pose_error(true_pose: FloatArray, est_pose: FloatArray) -> FloatArray:
    """true - estimate for (..., 3) poses, heading difference wrapped to (-pi, pi]."""
    e = np.asarray(true_pose, dtype=np.float64) - np.asarray(est_pose, dtype=np.float64)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def nees(err: FloatArray, cov: FloatArray, *, angle_index: int | None = 2) -> FloatArray:
    """Normalised estimation error squared e^T P^-1 e for err (..., d) and cov (..., d, d).

    Returns an array of the broadcast batch shape of ``err.shape[:-1]`` and ``cov.shape[:-2]`` (0-d for
    one (d,) error with one (d, d) covariance). Component ``angle_index`` of the
    error is wrapped to (-pi, pi] first (None: no angle component; the default 2 is the heading of a
    pose error). Rank-deficient covariances (:func:`is_rank_deficient`) give NaN. Solved in the
    eigenbasis of the symmetrised P, never by inverting it.
    """
    e = np.array(err, dtype=np.float64)  # a copy: the angle is wrapped in place
    p = np.asarray(cov, dtype=np.float64)
    if e.ndim == 0 or p.ndim < 2 or p.shape[-1] != p.shape[-2] or p.shape[-1] != e.shape[-1]:
        raise ValueError(f"cov must be (..., d, d) matching err (..., d), got {p.shape} and {e.shape}")
    d = e.shape[-1]
    if angle_index is not None:
        if not 0 <= angle_index < d:
            raise ValueError(f"angle_index must be in [0, {d}) or None, got {angle_index}")
        e[..., angle_index] = wrap_angle(e[..., angle_index])
    batch = np.broadcast_shapes(e.shape[:-1], p.shape[:-2])  # e.g. (N, d) errors with one (d, d) covariance
    e, p = np.broadcast_to(e, (*batch, d)), np.broadcast_to(p, (*batch, d, d))
    vals, vecs = np.linalg.eigh(0.5 * (p + np.swapaxes(p, -1, -2)))
    ok = (vals[..., -1] > 0) & (vals[..., 0] > RANK_TOL * vals[..., -1])
    proj = np.einsum("...ij,...i->...j", vecs, e)  # e in the eigenbasis
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sum(proj**2 / vals, axis=-1)
    return np.where(ok, out, np.nan)


def pose_nees(true_pose: FloatArray, est_pose: FloatArray, pose_cov: FloatArray) -> FloatArray:
    """Pose NEES (3 dof) with the heading error wrapped; NaN where ``pose_cov`` is rank-deficient."""
    return nees(pose_error(true_pose, est_pose), pose_cov, angle_index=2)


# ---------------------------------------------------------------------------------------- ATE
def align_se2(est_xy: FloatArray, ref_xy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rigid (rotation + translation, no scale) least-squares alignment of ``est_xy`` onto ``ref_xy``.

    Umeyama/Kabsch: with centred point sets X (est) and Y (ref), the cross-covariance S = Y^T X / N has
    SVD U D V^T and the optimal rotation is R = U diag(1, det(U V^T)) V^T; t = mean(ref) - R mean(est).
    Returns (R (2, 2), t (2,)) such that ``est_xy @ R.T + t`` is closest to ``ref_xy``.
    """
    x = as_trajectory(est_xy, "est_xy")[:, :2]
    y = as_trajectory(ref_xy, "ref_xy")[:, :2]
    if x.shape != y.shape:
        raise ValueError(f"est_xy and ref_xy must have the same shape, got {x.shape} and {y.shape}")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    s = (y - my).T @ (x - mx) / len(x)  # cross-covariance
    u, _, vt = np.linalg.svd(s)
    sign = np.sign(np.linalg.det(u @ vt)) or 1.0  # no reflections
    rot = u @ np.diag([1.0, sign]) @ vt
    return rot, my - rot @ mx


@dataclass(frozen=True, slots=True)
class ATEResult:
    """Absolute trajectory error of positions [m]: RMSE, mean, median and max of the per-pose errors."""

    rmse_m: float
    mean_m: float
    median_m: float
    max_m: float
    errors_m: FloatArray  # (N,) per-pose position error


def ate(est: FloatArray, ref: FloatArray, *, align: bool = True) -> ATEResult:
    """ATE of the positions of ``est`` (N, >=2) against ``ref`` (N, >=2) at the same timestamps.

    ``align=True`` first applies the SE(2) Umeyama alignment (the usual definition, as in ``evo``);
    ``align=False`` compares directly, which is meaningful here because the filter starts at the known
    start pose in the shared world frame.
    """
    e = as_trajectory(est, "est")[:, :2]
    r = as_trajectory(ref, "ref")[:, :2]
    if e.shape != r.shape:
        raise ValueError(f"est and ref must have the same length, got {len(e)} and {len(r)}")
    if align and len(e) >= 2:
        rot, t = align_se2(e, r)
        e = e @ rot.T + t
    err = np.linalg.norm(e - r, axis=1)
    return ATEResult(
        rmse_m=float(np.sqrt(np.mean(err**2))),
        mean_m=float(np.mean(err)),
        median_m=float(np.median(err)),
        max_m=float(np.max(err)),
        errors_m=err,
    )


def ate_rmse(true_xy: FloatArray, est_xy: FloatArray) -> float:
    """RMS position error [m] without alignment (known start): ``ate(est, true, align=False).rmse_m``."""
    return ate(est_xy, true_xy, align=False).rmse_m

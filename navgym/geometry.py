"""SE(2) helpers shared by every package (pure numpy)."""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
Pose2D: TypeAlias = FloatArray  # (3,) x [m], y [m], theta [rad]


def wrap_angle(a: float | FloatArray) -> float | FloatArray:
    """Wrap angles to (-pi, pi]."""
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)
    return float(w) if np.ndim(w) == 0 else w


def as_pose(p: object) -> Pose2D:
    """(x, y) or (x, y, theta) -> float64 (3,); raises ValueError otherwise."""
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.shape == (2,):
        a = np.array([a[0], a[1], 0.0])
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"pose must be finite (x, y) or (x, y, theta), got {p!r}")
    return a


def se2_compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """a (+) b: pose b expressed in frame a, returned in a's parent frame."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])])


def se2_inverse(a: Pose2D) -> Pose2D:
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2])])


def transform_points(pose: Pose2D, pts: FloatArray) -> FloatArray:
    """Body-frame points (N, 2) -> world frame (eq. 4.7: p_map = R(theta) p_robot + t)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    return np.asarray(pts, dtype=np.float64) @ rot.T + pose[:2]

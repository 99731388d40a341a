"""TUM trajectory files (``timestamp x y z qx qy qz qw`` per line), the format ``evo`` reads.

Planar poses (x, y, theta) are written with z = 0 and the yaw-only unit quaternion
(0, 0, sin(theta / 2), cos(theta / 2)); reading takes the yaw of any unit quaternion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from navgym.geometry import FloatArray, wrap_angle

__all__ = ["read_tum", "write_tum"]


def write_tum(path: str | Path, stamps_s: FloatArray, poses: FloatArray, *, header: str | None = None) -> Path:
    """Write N poses (N, 3) of (x [m], y [m], theta [rad]) stamped with ``stamps_s`` (N,) [s]."""
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) != len(t):
        raise ValueError(f"poses must be (N, 3) with N = len(stamps_s) = {len(t)}, got shape {p.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(t))):
        raise ValueError("stamps_s and poses must be finite")
    half = p[:, 2] / 2.0
    rows = np.column_stack(
        [t, p[:, 0], p[:, 1], np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)), np.sin(half), np.cos(half)]
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = "timestamp x y z qx qy qz qw" if header is None else header
    np.savetxt(path, rows, fmt="%.9f", header=head, comments="# ")
    return path


def read_tum(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """Read a TUM file: (stamps_s (N,), poses (N, 3) of x, y, yaw); '#' lines are comments."""
    path = Path(path)
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise ValueError(f"{path}:{lineno}: expected 8 values 'timestamp x y z qx qy qz qw', got {len(parts)}")
        try:
            rows.append([float(v) for v in parts])
        except ValueError as exc:
            raise ValueError(f"{path}:{lineno}: not a number in {s!r}") from exc
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 8)
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return a[:, 0].copy(), np.column_stack([a[:, 1], a[:, 2], wrap_angle(yaw)])

"""A small 2D pose graph (SE(2) nodes, relative-pose edges) solved by sparse Gauss-Newton / Levenberg-Marquardt.

Formulation after Grisetti, Kuemmerle, Stachniss and Burgard, "A tutorial on graph-based SLAM" (IEEE ITS
Magazine 2010), section IV: node i holds a pose x_i = (t_i, theta_i); an edge (i, j) holds the measured pose
z_ij of node j in node i's frame with information Omega_ij. Its error is

    e_ij = ( R_z^T (R_i^T (t_j - t_i) - t_z),  wrap(theta_j - theta_i - theta_z) )

and the graph minimises F(x) = sum_ij rho(e_ij^T Omega_ij e_ij) over every node but the anchor (node 0, held
fixed: the gauge). Each iteration linearises e_ij ~ e_ij + A_ij dx_i + B_ij dx_j, accumulates the sparse
H = sum J^T W Omega J and b = sum J^T W Omega e, solves (H + lambda diag H) dx = -b with scipy's sparse LU and
keeps the step only if F decreases (Levenberg-Marquardt). rho is Huber's loss on the Mahalanobis norm
r_ij = sqrt(e^T Omega e): weight 1 for r <= k, k / r above (iteratively reweighted least squares), so one
wrong loop closure pulls with a bounded force instead of a quadratic one.

Why not a library: the graphs here are a few hundred 3-dof nodes; GTSAM or g2o would each add a compiled
dependency for what is one sparse normal-equation solve per iteration (scipy is already required).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from navgym.geometry import FloatArray, wrap_angle

__all__ = ["Edge", "PoseGraph", "edge_arrays", "edge_error", "edge_jacobians"]

_R9, _C9 = (a.ravel() for a in np.meshgrid(np.arange(3), np.arange(3), indexing="ij"))  # a 3x3 block's indices


@dataclass(frozen=True, slots=True)
class Edge:
    """Node ``j``'s pose measured in node ``i``'s frame (``z``: dx, dy, dtheta) with information ``info`` (3, 3)."""

    i: int
    j: int
    z: FloatArray
    info: FloatArray
    kind: str = "odometry"  # "odometry" (consecutive nodes) or "loop" (a loop closure)


def _rot(th: float) -> FloatArray:
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s], [s, c]])


def edge_error(xi: FloatArray, xj: FloatArray, z: FloatArray) -> FloatArray:
    """e_ij (3,) of Grisetti et al. 2010 eq. (30) for poses ``xi``, ``xj`` and measurement ``z``."""
    ri_t, rz_t = _rot(xi[2]).T, _rot(z[2]).T
    e = np.empty(3)
    e[:2] = rz_t @ (ri_t @ (xj[:2] - xi[:2]) - z[:2])
    e[2] = wrap_angle(xj[2] - xi[2] - z[2])
    return e


def edge_jacobians(xi: FloatArray, xj: FloatArray, z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A_ij = d e / d x_i and B_ij = d e / d x_j (3, 3) (Grisetti et al. 2010 eq. (32))."""
    c, s = math.cos(xi[2]), math.sin(xi[2])
    rz_t = _rot(z[2]).T
    ri_t = np.array([[c, s], [-s, c]])
    dri_t = np.array([[-s, c], [-c, -s]])  # d R_i^T / d theta_i
    a = np.zeros((3, 3))
    a[:2, :2] = -rz_t @ ri_t
    a[:2, 2] = rz_t @ dri_t @ (xj[:2] - xi[:2])
    a[2, 2] = -1.0
    b = np.zeros((3, 3))
    b[:2, :2] = rz_t @ ri_t
    b[2, 2] = 1.0
    return a, b


def edge_arrays(
    x: FloatArray, i: NDArray[np.int64], j: NDArray[np.int64], z: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`edge_error` and :func:`edge_jacobians` of many edges at once: e (E, 3), A (E, 3, 3), B (E, 3, 3)
    for node poses ``x`` (N, 3), edge endpoints ``i``, ``j`` (E,) and measurements ``z`` (E, 3). With
    M = R_z^T R_i^T = R(-(theta_i + theta_z)): e_t = M (t_j - t_i) - R_z^T t_z, A_tt = -M, B_tt = M,
    A_t,theta = R_z^T (d R_i^T / d theta_i) (t_j - t_i) (Grisetti et al. 2010 eqs. (30), (32))."""
    xi, xj = x[i], x[j]
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    a1, a2 = ci * dx + si * dy, -si * dx + ci * dy  # R_i^T (t_j - t_i)
    b1, b2 = a1 - z[:, 0], a2 - z[:, 1]
    n = len(i)
    e = np.empty((n, 3))
    e[:, 0] = cz * b1 + sz * b2  # R_z^T (...)
    e[:, 1] = -sz * b1 + cz * b2
    e[:, 2] = wrap_angle(xj[:, 2] - xi[:, 2] - z[:, 2])
    c, s = np.cos(xi[:, 2] + z[:, 2]), np.sin(xi[:, 2] + z[:, 2])
    m = np.empty((n, 2, 2))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, s, -s, c
    a = np.zeros((n, 3, 3))
    b = np.zeros((n, 3, 3))
    a[:, :2, :2] = -m
    b[:, :2, :2] = m
    # d R_i^T / d theta_i (t_j - t_i) = (a2, -a1), then R_z^T
    a[:, 0, 2] = cz * a2 - sz * a1
    a[:, 1, 2] = -sz * a2 - cz * a1
    a[:, 2, 2] = -1.0
    b[:, 2, 2] = 1.0
    return e, a, b


@dataclass
class PoseGraph:
    """Nodes (``poses``, (N, 3)) and edges; :meth:`optimize` moves every node but node 0."""

    huber_k: float = 3.0  # Huber threshold on the Mahalanobis norm of an edge's error (sigmas)
    poses: list[FloatArray] = field(default_factory=list)
    edges: list[Edge] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.huber_k) and self.huber_k > 0):
            raise ValueError(f"huber_k must be finite and > 0, got {self.huber_k}")

    def add_node(self, pose: FloatArray) -> int:
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"a node pose must be a finite (x, y, theta), got {pose!r}")
        self.poses.append(p.copy())
        return len(self.poses) - 1

    def add_edge(self, i: int, j: int, z: FloatArray, info: FloatArray, kind: str = "odometry") -> None:
        n = len(self.poses)
        if not (0 <= i < n and 0 <= j < n and i != j):
            raise ValueError(f"an edge joins two different existing nodes in [0, {n}), got ({i}, {j})")
        zz = np.asarray(z, dtype=np.float64).reshape(-1)
        om = np.asarray(info, dtype=np.float64)
        if zz.shape != (3,) or not np.all(np.isfinite(zz)):
            raise ValueError(f"z must be a finite (dx, dy, dtheta), got {z!r}")
        if om.shape != (3, 3) or not np.all(np.isfinite(om)) or np.linalg.eigvalsh(0.5 * (om + om.T))[0] <= 0:
            raise ValueError(f"info must be a finite symmetric positive definite (3, 3) matrix, got {om!r}")
        if kind not in ("odometry", "loop"):
            raise ValueError(f"kind must be 'odometry' or 'loop', got {kind!r}")
        self.edges.append(Edge(i, j, zz, 0.5 * (om + om.T), kind))

    def cost(
        self,
        poses: FloatArray | None = None,
        stack: tuple[NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray] | None = None,
    ) -> float:
        """F(x) = sum rho(r^2): Huber's loss, r^2 below k^2, 2 k r - k^2 above."""
        x = np.asarray(self.poses) if poses is None else poses
        if not self.edges:
            return 0.0
        k = self.huber_k
        i, j, z, info = self._edge_stack() if stack is None else stack
        e, _a, _b = edge_arrays(x, i, j, z)
        r2 = np.maximum(np.einsum("ea,eab,eb->e", e, info, e), 0.0)
        r = np.sqrt(r2)
        return float(np.sum(np.where(r <= k, r2, 2.0 * k * r - k * k)))

    def _edge_stack(self) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray]:
        """The edges as arrays (i, j, z, info)."""
        return (
            np.array([ed.i for ed in self.edges], dtype=np.int64),
            np.array([ed.j for ed in self.edges], dtype=np.int64),
            np.array([ed.z for ed in self.edges], dtype=np.float64).reshape(-1, 3),
            np.array([ed.info for ed in self.edges], dtype=np.float64).reshape(-1, 3, 3),
        )

    def residuals(self) -> FloatArray:
        """Mahalanobis norm r_ij per edge at the current poses (for rejecting closures after a solve)."""
        x = np.asarray(self.poses)
        out = np.empty(len(self.edges))
        for k, ed in enumerate(self.edges):
            e = edge_error(x[ed.i], x[ed.j], ed.z)
            out[k] = math.sqrt(max(float(e @ ed.info @ e), 0.0))
        return out

    def optimize(self, max_iterations: int = 20, tol: float = 1e-9) -> int:
        """Levenberg-Marquardt on F with node 0 fixed; returns the iterations run. Poses are updated in place."""
        n = len(self.poses)
        if n < 2 or not self.edges:
            return 0
        x = np.asarray(self.poses, dtype=np.float64).copy()
        ei, ej, zs, info = self._edge_stack()
        f = self.cost(x, (ei, ej, zs, info))
        lam = 1e-4
        it = 0
        while it < max_iterations:
            it += 1
            e, a_m, b_m = edge_arrays(x, ei, ej, zs)
            r = np.sqrt(np.maximum(np.einsum("ea,eab,eb->e", e, info, e), 0.0))
            w = np.where(r <= self.huber_k, 1.0, self.huber_k / np.maximum(r, 1e-300))  # Huber IRLS weight
            om = w[:, None, None] * info
            b = np.zeros(3 * n)
            rows, cols, vals = [], [], []
            for p, jp in ((ei, a_m), (ej, b_m)):
                jt_om = np.einsum("eba,ebc->eac", jp, om)  # J^T Omega
                np.add.at(b, 3 * p[:, None] + np.arange(3), np.einsum("eac,ec->ea", jt_om, e))  # b = sum J^T Om e
                for q, jq in ((ei, a_m), (ej, b_m)):
                    h = np.einsum("eac,ecd->ead", jt_om, jq)  # H = sum J^T Omega J
                    rows.append((3 * p[:, None] + _R9).ravel())
                    cols.append((3 * q[:, None] + _C9).ravel())
                    vals.append(h.reshape(-1))
            h_full = sp.csc_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)
            )
            h_free = h_full[3:, 3:]  # node 0 is the anchor (gauge)
            b_free = b[3:]
            diag = h_free.diagonal()
            while True:
                damped = h_free + sp.diags(lam * np.maximum(diag, 1e-12))
                dx = spla.spsolve(damped.tocsc(), -b_free)  # (H + lambda diag H) dx = -b
                x_new = x.copy()
                x_new[1:] += dx.reshape(-1, 3)
                x_new[1:, 2] = wrap_angle(x_new[1:, 2])
                f_new = self.cost(x_new, (ei, ej, zs, info))
                if f_new <= f or lam > 1e8:
                    break
                lam *= 10.0
            if f_new > f:  # no step decreases F: at a minimum within numerical precision
                break
            x, df, f = x_new, f - f_new, f_new
            lam = max(lam / 10.0, 1e-9)
            if df <= tol * max(f, 1.0) or float(np.max(np.abs(dx))) < 1e-10:
                break
        self.poses = [p.copy() for p in x]
        return it

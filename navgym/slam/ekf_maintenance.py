"""Landmark-map maintenance of :class:`navgym.slam.ekf.EKFSLAM`: the test "two landmarks are one point",
merging them by an exact pseudo-measurement, and marginalising landmarks out of the state (with the
range-bias cross-covariance C of :mod:`navgym.slam.ekf_update`)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from navgym.geometry import FloatArray
from navgym.slam.ekf_update import symmetrize_inplace
from navgym.slam.motion import wrap_scalar

__all__ = ["LandmarkMaintenance"]


class LandmarkMaintenance:
    """Mixin over the filter's buffers (x, P, C, work), landmark count and known-correspondence ids."""

    _x: FloatArray
    _P: FloatArray
    _C: FloatArray
    _work: FloatArray
    _Sb: FloatArray | None
    _n_lm: int
    _ids: dict[int, int]

    @property
    def state_dim(self) -> int:
        return 3 + 2 * self._n_lm

    def _check_landmark(self, j: int) -> None:
        if not (isinstance(j, int | np.integer) and 0 <= j < self._n_lm):
            raise ValueError(f"landmark index must be an integer in [0, {self._n_lm}), got {j!r}")

    def landmark_pair_d2(self, j: int, k: int) -> float:
        """Squared Mahalanobis distance between landmarks j and k: the test of H0 "they are one point",
        d = m_j - m_k, S = P_jj + P_kk - P_jk - P_kj (the covariance of d), D^2 = d^T S^-1 d."""
        self._check_landmark(j)
        self._check_landmark(k)
        if j == k:
            raise ValueError(f"landmark_pair_d2 needs two different landmarks, got {j} twice")
        a, b = 3 + 2 * j, 3 + 2 * k
        d = self._x[a : a + 2] - self._x[b : b + 2]
        P = self._P
        S = P[a : a + 2, a : a + 2] + P[b : b + 2, b : b + 2] - P[a : a + 2, b : b + 2] - P[b : b + 2, a : a + 2]
        S = 0.5 * (S + S.T)
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        if not det > 0.0:
            return math.inf
        return float((d[0] * d[0] * S[1, 1] - 2.0 * d[0] * d[1] * S[0, 1] + d[1] * d[1] * S[0, 0]) / det)

    def merge_landmarks(self, j: int, k: int) -> None:
        """Fuse landmark k into landmark j and remove k: condition the state on m_j - m_k = 0 (an exact
        pseudo-measurement h(xi) = m_j - m_k, H = [.. I_j .. -I_k ..], R = 0: K = P H^T S^-1,
        xi <- xi - K d, P <- P - K S K^T, eq. 3.10-3.12 with R = 0), then marginalise k out. O(N^2)."""
        if self.landmark_pair_d2(j, k) == math.inf:
            raise ValueError(f"landmarks {j} and {k} have a singular difference covariance: cannot merge")
        n = self.state_dim
        a, b = 3 + 2 * j, 3 + 2 * k
        x, P = self._x[:n], self._P[:n, :n]
        L = P[:, a : a + 2] - P[:, b : b + 2]  # P H^T
        S = L[a : a + 2] - L[b : b + 2]  # H P H^T
        S = 0.5 * (S + S.T)
        K = np.linalg.solve(S, L.T).T  # eq. 3.10 (S symmetric)
        d = x[a : a + 2] - x[b : b + 2]
        x -= K @ d  # eq. 3.11 with z = 0
        x[2] = wrap_scalar(float(x[2]))
        P -= K @ L.T  # eq. 3.12: (I - K H) P
        if self._Sb is not None:
            C = self._C[:n]
            C -= K @ (C[a : a + 2] - C[b : b + 2])
        symmetrize_inplace(P, self._work[:n, :n])
        self.remove_landmarks([k])

    def remove_landmarks(self, indices: Sequence[int]) -> None:
        """Marginalise landmarks out of the state (delete their rows and columns); the others keep their
        order. Known-correspondence ids of removed landmarks are forgotten, the rest re-indexed."""
        drop = sorted({int(i) for i in indices})
        for i in drop:
            self._check_landmark(i)
        if not drop:
            return
        n = self.state_dim
        keep_lm = [i for i in range(self._n_lm) if i not in set(drop)]
        rows = np.r_[0:3, np.array([[3 + 2 * i, 4 + 2 * i] for i in keep_lm], dtype=np.intp).reshape(-1)]
        m = rows.size
        x_new = self._x[:n][rows]
        P_new = self._P[:n, :n][np.ix_(rows, rows)]
        self._x[:m] = x_new
        self._x[m:n] = 0.0
        self._P[:m, :m] = P_new
        self._P[m:n, :n] = 0.0
        self._P[:n, m:n] = 0.0
        c_new = self._C[:n][rows]
        self._C[:m] = c_new
        self._C[m:n] = 0.0
        new_index = {old: new for new, old in enumerate(keep_lm)}
        self._ids = {key: new_index[j] for key, j in self._ids.items() if j in new_index}
        self._n_lm = len(keep_lm)

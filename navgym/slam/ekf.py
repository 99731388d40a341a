"""EKF-SLAM with range-bearing landmarks (design document section 4.1, Algorithm 1).

State xi = [x, y, theta, m1x, m1y, ..., mNx, mNy] (eq. 4.1) and its covariance live in preallocated
buffers whose capacity doubles as landmarks are added; the active block is a view. Costs per call:
predict O(N) (only the pose block and the pose-landmark cross terms change), association O(N) per
detection (vectorised over all landmarks), landmark initialisation O(N), correction O(N^2) per detection.

Data association (eq. 4.3): D^2 < chi2.ppf(gate_prob, 2) associates to the nearest landmark;
D^2 > chi2.ppf(new_landmark_prob, 2) (a larger threshold) for every landmark starts a new one; in
between the detection is ambiguous and dropped (counted in ``rejected``), so a landmark is not
duplicated. A landmark takes at most one detection per ``update`` call (see ``EKFSLAM.update``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np

from navgym.geometry import FloatArray, as_pose, wrap_angle
from navgym.slam.ekf_config import EKFConfig, UpdateStats
from navgym.slam.ekf_maintenance import LandmarkMaintenance
from navgym.slam.ekf_predict import MotionPrediction
from navgym.slam.ekf_update import (
    N_BIAS,
    bias_row,
    inverse_measurement,
    joseph_update_inplace,
    mahalanobis_all,
    symmetrize_inplace,
)
from navgym.slam.motion import (
    twist_jacobian,
    wrap_scalar,
)
from navgym.slam.types import Detection

__all__ = ["EKFSLAM", "EKFConfig", "UpdateStats"]

logger = logging.getLogger(__name__)


class EKFSLAM(LandmarkMaintenance, MotionPrediction):
    """EKF-SLAM (Algorithm 1): ``predict`` with wheel odometry, ``update`` with landmark detections.

    >>> slam = EKFSLAM(start_pose=(0.0, 0.0, 0.0))
    >>> slam.predict(np.array([100, 120]))        # encoder tick increments (left, right)
    >>> stats = slam.update(detections)           # list[Detection] in the robot frame
    >>> slam.pose, slam.pose_cov, slam.landmarks
    """

    def __init__(
        self, start_pose: object = (0.0, 0.0, 0.0), config: EKFConfig | None = None, start_cov: object = None
    ) -> None:
        self.config = config or EKFConfig()
        self._gate = self.config.gate_d2
        self._new_d2 = self.config.new_landmark_d2
        self._jt = twist_jacobian(self.config.wheel_radius_m, self.config.half_track_m)
        c = self.config
        wb = c.wheel_bias_std
        sb = np.square(np.array([*c.range_bias_std, wb[0], wb[0], wb[1], c.gyro_bias_std]))
        self._Sb: FloatArray | None = np.diag(sb) if sb.any() else None  # consider covariance of beta
        self._lever = float(self.config.range_bias_lever_m)
        self.reset(start_pose, start_cov)

    # ---- state ---------------------------------------------------------------------------------
    def reset(self, start_pose: object = (0.0, 0.0, 0.0), start_cov: object = None) -> None:
        """Forget the map; the pose starts at ``start_pose`` with covariance ``start_cov`` (default 0)."""
        pose = as_pose(start_pose)
        cov = np.zeros((3, 3)) if start_cov is None else np.asarray(start_cov, dtype=np.float64)
        if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
            raise ValueError(f"start_cov must be a finite 3x3 matrix, got {start_cov!r}")
        cov = 0.5 * (cov + cov.T)
        if np.linalg.eigvalsh(cov)[0] < -1e-12 * max(1.0, float(np.abs(cov).max())):
            raise ValueError(f"start_cov must be positive semi-definite, got {start_cov!r}")
        cap = self.config.initial_capacity
        self._x = np.zeros(3 + 2 * cap)
        self._P = np.zeros((3 + 2 * cap, 3 + 2 * cap))
        self._work = np.zeros_like(self._P)
        self._C = np.zeros((3 + 2 * cap, N_BIAS))  # cov(error, beta); stays 0 without biases
        self._x[:3] = pose
        self._x[2] = wrap_angle(pose[2])
        self._P[:3, :3] = cov
        self._n_lm = 0
        self._ids: dict[int, int] = {}
        self.last_stats = UpdateStats()
        self.total_associated = 0
        self.total_new = 0
        self.total_rejected = 0
        self._warned_full = False

    @property
    def n_landmarks(self) -> int:
        return self._n_lm

    @property
    def mean(self) -> FloatArray:
        """State xi (3+2N,), a copy."""
        return self._x[: self.state_dim].copy()

    @property
    def cov(self) -> FloatArray:
        """Covariance (3+2N, 3+2N), a copy."""
        n = self.state_dim
        return self._P[:n, :n].copy()

    @property
    def pose(self) -> FloatArray:
        return self._x[:3].copy()

    @property
    def pose_cov(self) -> FloatArray:
        return self._P[:3, :3].copy()

    @property
    def landmarks(self) -> FloatArray:
        """Landmark positions (N, 2) [m]."""
        return self._x[3 : self.state_dim].reshape(self._n_lm, 2).copy()

    @property
    def landmark_covs(self) -> FloatArray:
        """Marginal covariance of each landmark (N, 2, 2)."""
        i = np.arange(3, self.state_dim, 2)
        out = np.empty((self._n_lm, 2, 2))
        out[:, 0, 0] = self._P[i, i]
        out[:, 0, 1] = self._P[i, i + 1]
        out[:, 1, 0] = self._P[i + 1, i]
        out[:, 1, 1] = self._P[i + 1, i + 1]
        return out

    @property
    def bias_cross_cov(self) -> FloatArray:
        """cov(state error, beta) (3+2N, 5), beta = (range scale, offset, wheel radii L/R, track), a copy."""
        return self._C[: self.state_dim].copy()

    @property
    def known_ids(self) -> dict[int, int]:
        """Known-correspondence mode: external landmark id -> landmark index."""
        return dict(self._ids)

    # ---- update --------------------------------------------------------------------------------
    def update(self, detections: Sequence[Detection], *, new_allowed: Sequence[bool] | None = None) -> UpdateStats:
        """Correct with detections of unknown correspondence (Algorithm 1 lines 6-18).

        Association (eq. 4.3) is decided for the whole scan against the predicted state, so it does
        not depend on the order of the detections: pairs with D^2 < gate are matched greedily in
        increasing D^2, each landmark and detection at most once; an unmatched detection whose D^2
        exceeds the new-landmark threshold for every landmark starts a landmark; the rest are
        dropped. Matched detections then correct the state sequentially (in the order given), and
        new landmarks are initialised last, from the corrected state. ``new_allowed[i]`` False forbids
        detection i to start a landmark (it is then counted in ``rejected``); default all allowed.
        """
        dets = [self._check_detection(det) for det in detections]
        if new_allowed is not None and len(new_allowed) != len(dets):
            raise ValueError(f"new_allowed needs one flag per detection, got {len(new_allowed)} for {len(dets)}")
        assign = [-1] * len(dets)
        is_new = [False] * len(dets)
        if dets and self._n_lm:
            n = self.state_dim
            z = np.array([d[0] for d in dets])
            R = np.array([d[1] for d in dets])
            d2 = self._d2(n, z, R)  # (D, N)
            cand = np.argwhere(d2 < self._gate)
            taken: set[int] = set()
            for i, j in cand[np.argsort(d2[cand[:, 0], cand[:, 1]], kind="stable")].tolist():
                if assign[i] < 0 and j not in taken:
                    assign[i] = j
                    taken.add(j)
            best = d2.min(axis=1)
            is_new = [assign[i] < 0 and bool(best[i] > self._new_d2) for i in range(len(dets))]
        elif dets:
            is_new = [True] * len(dets)
        if new_allowed is not None:
            is_new = [is_new[i] and bool(new_allowed[i]) for i in range(len(dets))]
        nis: list[float] = []
        rejected = 0
        for i, (z_i, R_i) in enumerate(dets):
            if assign[i] >= 0:
                v = self._correct(assign[i], z_i, R_i)
                if v is None:
                    assign[i] = -1
                    rejected += 1
                else:
                    nis.append(v)
            elif not is_new[i]:
                rejected += 1  # ambiguous (gate < D^2 < new threshold), its landmark was taken, or forbidden
        new = 0
        n_before = self._n_lm
        for i, (z_i, R_i) in enumerate(dets):
            if is_new[i]:
                if self._n_lm > n_before:  # two new detections of one object in a scan must not both start one
                    n = self.state_dim
                    d2_new = self._d2(n, z_i, R_i)[n_before:]
                    if float(d2_new.min()) <= self._new_d2:
                        rejected += 1
                        continue
                if self._add_landmark(z_i, R_i):
                    assign[i] = self._n_lm - 1
                    new += 1
                else:
                    rejected += 1
        return self._finish(len(nis), new, rejected, nis, assign)

    def update_known(self, detections: Sequence[Detection], ids: Sequence[int]) -> UpdateStats:
        """Correct with known correspondences: ``ids[i]`` is the external id of detection i's landmark.

        Detections of known ids correct the state in the order given; unseen ids are initialised
        afterwards (as in ``update``); repeated unseen ids in one call are initialised once and then
        used as corrections.
        """
        if len(ids) != len(detections):
            raise ValueError(f"need one id per detection, got {len(ids)} ids for {len(detections)} detections")
        dets = [self._check_detection(det) for det in detections]
        keys = [int(v) for v in ids]
        assign = [-1] * len(dets)
        nis: list[float] = []
        new = rejected = 0
        for i in sorted(range(len(dets)), key=lambda i: keys[i] not in self._ids):  # known ids first, in order
            z_i, R_i = dets[i]
            j = self._ids.get(keys[i])
            if j is not None:  # a known id, or a repeated id of a landmark initialised in this call
                v = self._correct(j, z_i, R_i)
                if v is None:
                    rejected += 1
                else:
                    nis.append(v)
                    assign[i] = j
            elif self._add_landmark(z_i, R_i):
                self._ids[keys[i]] = self._n_lm - 1
                assign[i] = self._n_lm - 1
                new += 1
            else:
                rejected += 1
        return self._finish(len(nis), new, rejected, nis, assign)

    def pose_measurement_update(self, z: FloatArray, R: FloatArray, gate_d2: float = math.inf) -> float:
        """Correct with a direct measurement of the pose z = (x, y, theta) + N(0, R): h(xi) = xi[:3],
        H = [I_3 0] (eq. 3.9-3.12; heading innovation wrapped). Returns the NIS; a NIS above ``gate_d2``
        leaves the state unchanged (the caller compares the NIS with its gate). O(N^2)."""
        zz = np.asarray(z, dtype=np.float64).reshape(-1)
        RR = np.asarray(R, dtype=np.float64)
        if zz.shape != (3,) or RR.shape != (3, 3) or not (np.all(np.isfinite(zz)) and np.all(np.isfinite(RR))):
            raise ValueError(f"need a finite pose z (3,) and R (3, 3), got {z!r}, {R!r}")
        n = self.state_dim
        x, P = self._x[:n], self._P[:n, :n]
        L = P[:, :3].copy()  # P H^T
        S = L[:3] + 0.5 * (RR + RR.T)  # H P H^T + R
        nu = zz - x[:3]
        nu[2] = wrap_scalar(float(nu[2]))  # innovation, eq. 3.9
        nis = float(nu @ np.linalg.solve(S, nu))
        if not nis <= gate_d2:
            return nis
        K = np.linalg.solve(S, L.T).T  # eq. 3.10
        x += K @ nu  # eq. 3.11
        x[2] = wrap_scalar(float(x[2]))
        P += K @ S @ K.T - K @ L.T - L @ K.T  # expanded Joseph form of eq. 3.12
        if self._Sb is not None:  # a pose measurement does not depend on the range bias: C -= K H C
            self._C[:n] -= K @ self._C[:3].copy()
        symmetrize_inplace(P, self._work[:n, :n])
        return nis

    def inflate_pose_cov(self, extra: FloatArray) -> None:
        """P_rr += extra (3x3 PSD): admit extra pose uncertainty (a process-noise step with no motion)."""
        q = np.asarray(extra, dtype=np.float64)
        if q.shape != (3, 3) or not np.all(np.isfinite(q)) or np.linalg.eigvalsh(0.5 * (q + q.T))[0] < 0.0:
            raise ValueError(f"extra must be a finite positive semi-definite 3x3 matrix, got {extra!r}")
        self._P[:3, :3] += 0.5 * (q + q.T)

    # ---- internals -----------------------------------------------------------------------------
    def _finish(self, assoc: int, new: int, rejected: int, nis: list[float], assign: list[int]) -> UpdateStats:
        if assoc:  # sequential corrections leave rounding-level asymmetry; remove it once per call
            n = self.state_dim
            symmetrize_inplace(self._P[:n, :n], self._work[:n, :n])
        self.last_stats = UpdateStats(assoc, new, rejected, tuple(nis), tuple(assign))
        self.total_associated += assoc
        self.total_new += new
        self.total_rejected += rejected
        return self.last_stats

    def _check_detection(self, det: object) -> tuple[FloatArray, FloatArray]:
        z = np.asarray(getattr(det, "z", None), dtype=np.float64)
        R = np.asarray(getattr(det, "R", None), dtype=np.float64)
        if z.shape != (2,) or not (math.isfinite(z[0]) and math.isfinite(z[1])):
            raise ValueError(f"detection z must be finite (range, bearing), got {getattr(det, 'z', det)!r}")
        if not self.config.min_range_m <= z[0] <= self.config.max_range_m:
            raise ValueError(
                f"detection range {z[0]} m outside [min_range_m, max_range_m] = "
                f"[{self.config.min_range_m}, {self.config.max_range_m}]"
            )
        if R.shape != (2, 2) or not all(math.isfinite(v) for v in R.flat):
            raise ValueError(f"detection R must be a finite 2x2 matrix, got {getattr(det, 'R', det)!r}")
        r00, r01, r10, r11 = R.flat
        off = 0.5 * (r01 + r10)
        if not (r00 > 0.0 and r00 * r11 - off * off > 0.0):
            raise ValueError(f"detection R must be symmetric positive definite, got {R.tolist()}")
        return np.array([z[0], wrap_scalar(z[1])]), np.array([[r00, off], [off, r11]])

    def _d2(self, n: int, z: FloatArray, R: FloatArray) -> FloatArray:
        if self._Sb is None:
            return mahalanobis_all(self._x[:n], self._P[:n, :n], self._n_lm, z, R)
        return mahalanobis_all(
            self._x[:n], self._P[:n, :n], self._n_lm, z, R, C=self._C[:n], Sb=self._Sb, lever_m=self._lever
        )

    def _correct(self, j: int, z: FloatArray, R: FloatArray) -> float | None:
        n = self.state_dim
        x, P, work = self._x[:n], self._P[:n, :n], self._work[:n, :n]
        if self._Sb is None:
            return joseph_update_inplace(x, P, j, z, R, work, symmetrize=False)
        return joseph_update_inplace(x, P, j, z, R, work, False, C=self._C[:n], Sb=self._Sb, lever_m=self._lever)

    def _grow(self) -> None:
        cap = 2 * ((self._x.size - 3) // 2)
        size = 3 + 2 * cap
        n = self.state_dim
        x = np.zeros(size)
        P = np.zeros((size, size))
        x[:n] = self._x[:n]
        P[:n, :n] = self._P[:n, :n]
        C = np.zeros((size, N_BIAS))
        C[:n] = self._C[:n]
        self._x, self._P, self._work, self._C = x, P, np.zeros_like(P), C

    def _add_landmark(self, z: FloatArray, R: FloatArray) -> bool:
        """Initialise a landmark by inverting h (Algorithm 1 line 11), covariance via G_x, G_z. O(N)."""
        if self._n_lm >= self.config.max_landmarks:
            if not self._warned_full:
                logger.warning("landmark capacity max_landmarks=%d reached; new detections dropped", self._n_lm)
                self._warned_full = True
            return False
        n = self.state_dim
        if n + 2 > self._x.size:
            self._grow()
        x, P = self._x, self._P
        m, g_x, g_z = inverse_measurement(x[:3], z)
        cross = g_x @ P[:3, :n]  # cov(m_new, xi) = G_x cov(pose, xi)
        p_mm = cross[:, :3] @ g_x.T + g_z @ R @ g_z.T  # G_x P_rr G_x^T + G_z R G_z^T
        if self._Sb is not None:
            # e_m = G_x e_pose - G_z (D beta + v): the bias terms of cov(m, xi), cov(m) and cov(m, beta)
            C = self._C
            gd = g_z[:, 0:1] * bias_row(float(z[0]), self._lever)[None, :]  # G_z D (D's bearing row is 0)
            cross -= gd @ C[:n].T
            gx_c = g_x @ C[:3]
            p_mm += gd @ self._Sb @ gd.T - gx_c @ gd.T - gd @ gx_c.T
            C[n] = gx_c[0] - (gd @ self._Sb)[0]
            C[n + 1] = gx_c[1] - (gd @ self._Sb)[1]
        x[n : n + 2] = m
        P[n : n + 2, :n] = cross
        P[:n, n : n + 2] = cross.T
        P[n : n + 2, n : n + 2] = 0.5 * (p_mm + p_mm.T)
        self._n_lm += 1
        return True

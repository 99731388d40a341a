"""Landmark management and the lost indicator of the SLAM pipeline (pure numpy).

``LandmarkBook`` keeps, per landmark of the filter's state (same order), how often it was associated,
when it was born and whether it is confirmed:

- a new landmark is *tentative*; ``confirm_hits`` associations (the initialising detection counts)
  confirm it;
- a tentative landmark not confirmed within ``tentative_max_age_steps`` frames is pruned: marginalised
  out of the state (a wall fragment or a one-off false detection);
- two landmarks that are statistically one point (D^2 = d^T S^-1 d < chi2.ppf(merge_prob, 2), with d the
  difference of their positions and S its covariance, :meth:`EKFSLAM.landmark_pair_d2`), or physically
  one (centres closer than ``landmark_min_separation_m``: two pillars of the nominal radius minus its
  tolerance cannot stand closer; an over-confident filter fails the statistical test on duplicates mm
  apart), are merged by conditioning the state on d = 0 (:meth:`EKFSLAM.merge_landmarks`);
- while the filter is lost, a detection whose landmark would lie within ``relocalise_radius_m`` of a
  confirmed landmark may not start a new one: the map is re-observed, not duplicated.

``LostMonitor`` raises the lost flag when the estimate is inconsistent (the mean of the last
``lost_nis_window`` NIS values above the chi2.ppf(lost_nis_prob, 2 W) / W band) or has gone
``lost_after_steps`` frames without a localising update while there is a map. While lost, the pipeline
starts no landmark near a confirmed one. Lost for want of updates, the pose covariance is inflated and
the pipeline neither corrects with nearest-neighbour association nor maps near the map; it searches a
pose that explains the detections with the confirmed landmarks (:func:`relocalise`, unambiguous or
nothing) and applies it as a pose measurement. Lost for a high NIS while still localising, it keeps
correcting (a search with an inflated covariance on a regular pillar grid did more harm than good under
the harsh profile). Either way the flag clears after ``relocalise_steps`` consecutive frames whose
corrections all pass the association gate.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.ekf import EKFSLAM, UpdateStats
from navgym.slam.settings import SlamSettings
from navgym.slam.types import Detection

__all__ = ["MERGE_PREFILTER_M", "LandmarkBook", "LostMonitor", "relocalise"]

# Only landmark pairs closer than this are tested for a merge (cost O(N^2) distances, few D^2 tests); the
# worlds' distinct pillars are >= 1 m apart, and a duplicate of a pillar is within its diameter.
MERGE_PREFILTER_M = 0.5


class LandmarkBook:
    """Per-landmark bookkeeping in the filter's landmark order (see the module docstring)."""

    def __init__(self, settings: SlamSettings) -> None:
        self.settings = settings
        self._merge_d2 = float(chi2.ppf(settings.merge_prob, 2))
        self.hits = np.zeros(0, dtype=np.int64)
        self.born = np.zeros(0, dtype=np.int64)
        self.confirmed = np.zeros(0, dtype=bool)
        self.frame = 0
        self.total_merged = 0
        self.total_pruned = 0

    def new_allowed(self, ekf: EKFSLAM, dets: Sequence[Detection], *, lost: bool) -> list[bool] | None:
        """Per detection, whether it may start a landmark (None: all may). Only restricted while lost."""
        if not lost or not dets or not self.confirmed.any():
            return None
        pose = ekf.pose
        lm = ekf.landmarks[self.confirmed]
        z = np.array([d.z for d in dets])
        a = pose[2] + z[:, 1]
        m = pose[:2] + z[:, :1] * np.column_stack([np.cos(a), np.sin(a)])  # inverse of eq. 3.23
        dist = np.linalg.norm(m[:, None, :] - lm[None, :, :], axis=2).min(axis=1)
        return [bool(v > self.settings.relocalise_radius_m) for v in dist]

    def record(self, stats: UpdateStats, n_before: int) -> None:
        """Count this frame's associations and append the landmarks it created (indices >= n_before)."""
        for j in stats.assignments:
            if 0 <= j < n_before:
                self.hits[j] += 1
        n_now = n_before + stats.new
        k = n_now - len(self.hits)
        if k > 0:
            self.hits = np.concatenate([self.hits, np.ones(k, dtype=np.int64)])
            self.born = np.concatenate([self.born, np.full(k, self.frame, dtype=np.int64)])
            self.confirmed = np.concatenate([self.confirmed, np.zeros(k, dtype=bool)])
        self.confirmed |= self.hits >= self.settings.confirm_hits
        self.frame += 1

    def maintain(self, ekf: EKFSLAM) -> tuple[int, int]:
        """Merge statistically identical landmarks, then prune stale tentative ones: (merged, pruned)."""
        merged = 0
        while True:
            pair = self._merge_candidate(ekf)
            if pair is None:
                break
            j, k = pair
            ekf.merge_landmarks(j, k)
            self.hits[j] += self.hits[k]
            self.born[j] = min(self.born[j], self.born[k])
            self.confirmed[j] |= self.confirmed[k]
            self._delete([k])
            merged += 1
        stale = np.flatnonzero(~self.confirmed & (self.frame - self.born > self.settings.tentative_max_age_steps))
        if stale.size:
            ekf.remove_landmarks(stale.tolist())
            self._delete(stale.tolist())
        self.total_merged += merged
        self.total_pruned += int(stale.size)
        return merged, int(stale.size)

    def _merge_candidate(self, ekf: EKFSLAM) -> tuple[int, int] | None:
        n = ekf.n_landmarks
        if n < 2:
            return None
        lm = ekf.landmarks
        d = np.linalg.norm(lm[:, None, :] - lm[None, :, :], axis=2)
        jj, kk = np.nonzero(np.triu(d < MERGE_PREFILTER_M, k=1))
        best: tuple[float, int, int] | None = None
        sep = self.settings.landmark_min_separation_m
        for j, k in zip(jj.tolist(), kk.tolist(), strict=True):
            d2 = ekf.landmark_pair_d2(j, k)
            # statistically one point, or physically one: two pillars cannot stand closer than this
            if (d2 < self._merge_d2 or d[j, k] < sep) and d2 < math.inf and (best is None or d2 < best[0]):
                best = (d2, j, k)
        return None if best is None else (best[1], best[2])  # j < k: the older landmark is kept

    def _delete(self, idx: list[int]) -> None:
        keep = np.ones(len(self.hits), dtype=bool)
        keep[idx] = False
        self.hits, self.born, self.confirmed = self.hits[keep], self.born[keep], self.confirmed[keep]


class LostMonitor:
    """The lost flag (see the module docstring)."""

    def __init__(self, settings: SlamSettings) -> None:
        self.settings = settings
        w = settings.lost_nis_window
        self._nis_hi = float(chi2.ppf(settings.lost_nis_prob, 2 * w) / w)  # band of a mean of w chi2(2)
        self._window: deque[float] = deque(maxlen=w)
        self.lost = False
        self.fixed = False  # while lost: a re-localisation hypothesis was applied, normal updates resumed
        self.reason: str | None = None
        self.steps_since_localised = 0
        self._good = 0
        self.times_lost = 0

    @property
    def nis_threshold(self) -> float:
        return self._nis_hi

    def observe(self, nis: Sequence[float], localised: bool, *, gate_d2: float, has_map: bool = True) -> bool:
        """Update with this frame's NIS values; True when the flag was raised by this frame. The
        no-update criterion needs a map (``has_map``: confirmed landmarks to re-localise against)."""
        self.steps_since_localised = 0 if localised else self.steps_since_localised + 1
        s = self.settings
        if not self.lost:
            self._window.extend(float(v) for v in nis)
            full = len(self._window) == self._window.maxlen
            if full and float(np.mean(self._window)) > self._nis_hi:
                self.reason = "nis"
            elif has_map and self.steps_since_localised >= s.lost_after_steps:
                self.reason = "no_update"
            else:
                return False
            # inconsistent but still localising (NIS): keep correcting, only no new landmarks near the map;
            # no localising update for long: the pose is unknown, search (fixed False)
            self.lost, self.fixed, self._good = True, self.reason == "nis", 0
            self._window.clear()
            self.times_lost += 1
            return True
        if localised and self.fixed:
            consistent = all(v < gate_d2 for v in nis)
            self._good = self._good + 1 if consistent else 0
            self.fixed = consistent  # an inconsistent correction after the fix: search again
            if self._good >= s.relocalise_steps:
                self.lost, self.fixed, self.reason = False, False, None
        return False


def relocalise(
    pose: FloatArray,
    pose_cov: FloatArray,
    dets: Sequence[Detection],
    landmarks: FloatArray,
    *,
    inlier_m: float = 0.15,
    min_inliers: int = 3,
    distinct_m: float = 0.3,
    use_prior: bool = True,
) -> FloatArray | None:
    """A pose (x, y, theta) that puts at least ``min_inliers`` detections within ``inlier_m`` of
    confirmed ``landmarks`` (M, 2), or None when there is none or it is ambiguous.

    Hypotheses come from pairs of detections matched to pairs of landmarks of the same separation (the
    2-point rigid alignment: theta from the two directions, t = m_1 - R(theta) p_1). Among those with at
    least ``min_inliers`` inliers the best is the closest to the current estimate in Mahalanobis distance
    D^2 (``pose``, ``pose_cov``; heading wrapped): more inliers do not win, since a pillar grid shifted by
    one spacing can explain more detections with a partial map. It is ambiguous, and rejected, if another
    hypothesis farther than ``distinct_m`` from it explains as many detections with D^2 within
    chi2.ppf(0.99, 2) = 9.21 of it, or one fewer with a smaller D^2; or if its own D^2 exceeds
    chi2.ppf(0.999, 3). ``use_prior`` False (lost for so long that the estimate says nothing): the
    hypothesis with the most inliers, rejected if any other farther than ``distinct_m`` explains as many
    (a symmetric map, such as a pillar grid, then never re-localises: the robot stays lost).
    """
    if len(dets) < 2 or len(landmarks) < 2:
        return None
    z = np.array([d.z for d in dets])
    p = z[:, :1] * np.column_stack([np.cos(z[:, 1]), np.sin(z[:, 1])])  # detections in the robot frame
    m = np.asarray(landmarks, dtype=np.float64)
    di = np.linalg.norm(p[:, None] - p[None], axis=2)
    dj = np.linalg.norm(m[:, None] - m[None], axis=2)
    i1, i2 = np.triu_indices(len(p), 1)
    j1, j2 = np.nonzero(~np.eye(len(m), dtype=bool))
    ok = np.abs(di[i1, i2][:, None] - dj[j1, j2][None, :]) < 2.0 * inlier_m
    a, b = np.nonzero(ok)
    if a.size == 0:
        return None
    pi1, pi2, mj1, mj2 = p[i1[a]], p[i2[a]], m[j1[b]], m[j2[b]]
    th = np.arctan2(*(mj2 - mj1).T[::-1]) - np.arctan2(*(pi2 - pi1).T[::-1])
    c, s = np.cos(th), np.sin(th)
    tx = mj1[:, 0] - (c * pi1[:, 0] - s * pi1[:, 1])
    ty = mj1[:, 1] - (s * pi1[:, 0] + c * pi1[:, 1])
    wx = tx[:, None] + c[:, None] * p[None, :, 0] - s[:, None] * p[None, :, 1]  # (H, D) detections in the world
    wy = ty[:, None] + s[:, None] * p[None, :, 0] + c[:, None] * p[None, :, 1]
    d = np.hypot(wx[:, :, None] - m[None, None, :, 0], wy[:, :, None] - m[None, None, :, 1]).min(axis=2)
    count = (d < inlier_m).sum(axis=1)
    hyp = np.column_stack([tx, ty, wrap_angle(th)])
    e = hyp - pose
    e[:, 2] = wrap_angle(e[:, 2])
    d2 = np.einsum("hi,hi->h", e, np.linalg.solve(pose_cov + 1e-12 * np.eye(3), e.T).T)
    ok = count >= min_inliers
    if not ok.any():
        return None

    def far_of(k: int) -> NDArray[np.bool_]:
        return np.asarray(np.hypot(*(hyp[:, :2] - hyp[k, :2]).T) > distinct_m)

    if not use_prior:
        best = int(np.argmax(np.where(ok, count, -1)))
        return None if np.any(far_of(best) & (count >= count[best])) else np.asarray(hyp[best], dtype=np.float64)
    best = int(np.flatnonzero(ok)[np.argmin(d2[ok])])
    if d2[best] > chi2.ppf(0.999, 3):
        return None
    # vetoed by another alignment that explains as many detections and is about as close to the estimate,
    # or explains one fewer (with a partial map the true pose may) and is closer to it
    far = far_of(best)
    rival = (count >= count[best]) & (d2 < d2[best] + chi2.ppf(0.99, 2))
    rival |= (count == count[best] - 1) & (d2 < d2[best])
    if np.any(far & rival):
        return None
    return np.asarray(hyp[best], dtype=np.float64)

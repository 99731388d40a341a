"""Landmark management and the lost indicator of the SLAM pipeline (pure numpy).

``LandmarkBook`` keeps, per landmark of the filter's state (same order), how often it was associated,
when it was born and whether it is confirmed:

- a new landmark is *tentative*; ``confirm_hits`` associations (the initialising detection counts)
  confirm it;
- a tentative landmark not confirmed within ``tentative_max_age_steps`` frames is pruned: marginalised
  out of the state (a wall fragment or a one-off false detection);
- two landmarks that are statistically one point (D^2 = d^T S^-1 d < chi2.ppf(merge_prob, 2), with d the
  difference of their positions and S its covariance, :meth:`EKFSLAM.landmark_pair_d2`) are merged by
  conditioning the state on d = 0 (:meth:`EKFSLAM.merge_landmarks`);
- while the filter is lost, a detection whose landmark would lie within ``relocalise_radius_m`` of a
  confirmed landmark may not start a new one: the map is re-observed, not duplicated.

``LostMonitor`` raises the lost flag when the estimate is inconsistent (the mean of the last
``lost_nis_window`` NIS values above the chi2.ppf(lost_nis_prob, 2 W) / W band) or has gone
``lost_after_steps`` frames without a localising update, and clears it after ``relocalise_steps``
consecutive frames whose corrections all pass the association gate.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np
from scipy.stats import chi2

from navgym.slam.ekf import EKFSLAM, UpdateStats
from navgym.slam.settings import SlamSettings
from navgym.slam.types import Detection

__all__ = ["MERGE_PREFILTER_M", "LandmarkBook", "LostMonitor"]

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
        for j, k in zip(jj.tolist(), kk.tolist(), strict=True):
            d2 = ekf.landmark_pair_d2(j, k)
            if d2 < self._merge_d2 and (best is None or d2 < best[0]):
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
        self.reason: str | None = None
        self.steps_since_localised = 0
        self._good = 0
        self.times_lost = 0

    @property
    def nis_threshold(self) -> float:
        return self._nis_hi

    def observe(self, nis: Sequence[float], localised: bool, *, gate_d2: float) -> bool:
        """Update with this frame's NIS values; True when the flag was raised by this frame."""
        self.steps_since_localised = 0 if localised else self.steps_since_localised + 1
        s = self.settings
        if not self.lost:
            self._window.extend(float(v) for v in nis)
            full = len(self._window) == self._window.maxlen
            if full and float(np.mean(self._window)) > self._nis_hi:
                self.reason = "nis"
            elif self.steps_since_localised >= s.lost_after_steps:
                self.reason = "no_update"
            else:
                return False
            self.lost, self._good = True, 0
            self._window.clear()
            self.times_lost += 1
            return True
        if localised:
            self._good = self._good + 1 if all(v < gate_d2 for v in nis) else 0
            if self._good >= s.relocalise_steps:
                self.lost, self.reason = False, None
        return False

"""Regulated pure pursuit: follow a planned (N, 2) path with a differential-drive robot.

The classic pure pursuit law steers along the circular arc through the robot and a *carrot* point
on the path one lookahead distance ahead: with the carrot at (x_c, y_c) in the robot frame and
L^2 = x_c^2 + y_c^2, the arc's curvature is kappa = 2 y_c / L^2 and the command is omega = v kappa.
The *regulated* variant (Macenski et al. 2023, Nav2's RegulatedPurePursuitController) then shapes v:

- the lookahead grows with speed, L = clip(v t_lookahead, L_min, L_max);
- v is cut on tight turns, v *= r / r_min when the arc radius r = 1/|kappa| is below r_min;
- v is cut near obstacles, v *= clearance / d_scaling when the clearance is below d_scaling;
- v is cut on the approach to the goal, v *= s_remaining / d_approach;
- when the carrot is more than a threshold off the heading the robot rotates in place (v = 0).

The output is always inside the TurtleBot3 limits (by default the OpenCR firmware clamps
|v| <= 0.2108 m/s, |omega| <= 2.635 rad/s); when omega would saturate, v is scaled with it so
the commanded curvature is kept. Pure numpy, no simulator imports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.constants import FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_LINEAR_MPS
from navgym.geometry import wrap_angle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PurePursuitConfig:
    """Tuning of :class:`PurePursuit` (names and defaults follow Nav2's RPP, scaled to the Burger)."""

    max_linear_mps: float = FIRMWARE_MAX_LINEAR_MPS
    max_angular_radps: float = FIRMWARE_MAX_ANGULAR_RADPS
    lookahead_time_s: float = 1.5  # L = v * t, clipped to [min, max]
    min_lookahead_m: float = 0.25
    max_lookahead_m: float = 0.6
    rotate_to_heading_threshold_rad: float = math.pi / 3  # rotate in place above this carrot bearing
    rotate_gain: float = 2.5  # omega = gain * bearing while rotating in place (then clipped)
    regulated_min_radius_m: float = 0.5  # curvature regulation below this arc radius
    regulated_min_linear_mps: float = 0.04  # floor of the curvature / obstacle regulation
    obstacle_scaling_distance_m: float = 0.25  # obstacle regulation when clearance is below this
    approach_distance_m: float = 0.5  # goal approach regulation below this remaining length
    min_approach_linear_mps: float = 0.04
    goal_tolerance_m: float = 0.05  # stop when this close to the path's end

    def __post_init__(self) -> None:
        positive = {
            "max_linear_mps": self.max_linear_mps,
            "max_angular_radps": self.max_angular_radps,
            "lookahead_time_s": self.lookahead_time_s,
            "min_lookahead_m": self.min_lookahead_m,
            "rotate_gain": self.rotate_gain,
            "approach_distance_m": self.approach_distance_m,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.max_lookahead_m) and self.max_lookahead_m >= self.min_lookahead_m):
            raise ValueError(
                f"max_lookahead_m must be finite and >= min_lookahead_m ({self.min_lookahead_m}), "
                f"got {self.max_lookahead_m}"
            )
        if not 0 < self.rotate_to_heading_threshold_rad <= math.pi:
            raise ValueError(
                f"rotate_to_heading_threshold_rad must be in (0, pi], got {self.rotate_to_heading_threshold_rad}"
            )
        nonneg = {
            "regulated_min_radius_m": self.regulated_min_radius_m,
            "obstacle_scaling_distance_m": self.obstacle_scaling_distance_m,
            "goal_tolerance_m": self.goal_tolerance_m,
        }
        for name, value in nonneg.items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        for name, value in {
            "regulated_min_linear_mps": self.regulated_min_linear_mps,
            "min_approach_linear_mps": self.min_approach_linear_mps,
        }.items():
            if not (math.isfinite(value) and 0 <= value <= self.max_linear_mps):
                raise ValueError(f"{name} must be in [0, max_linear_mps={self.max_linear_mps}], got {value}")


@dataclass(frozen=True, slots=True)
class ControlCommand:
    """One follower output: the command plus what produced it (for plots, logs and tests)."""

    v_mps: float
    omega_radps: float
    carrot_xy: FloatArray  # (2,) world lookahead point
    curvature_1pm: float  # kappa of the pursuit arc [1/m]
    lookahead_m: float
    cross_track_m: float  # distance from the robot to the path
    remaining_m: float  # path length left from the robot's projection to the end
    mode: str  # "track", "rotate" or "arrived"


# ---------------------------------------------------------------------------------- pure helpers
def _as_path(path: FloatArray) -> FloatArray:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1 or not np.all(np.isfinite(p)):
        raise ValueError(f"path must be a finite (N>=1, 2) array, got shape {p.shape}")
    return p


def project_onto_path(path: FloatArray, xy: FloatArray, start_index: int = 0) -> tuple[int, float, float]:
    """Closest point of the polyline ``path[start_index:]`` to ``xy``.

    Returns (segment index i, fraction t in [0, 1] along segment i -> i+1, distance [m]). A single
    point path returns (0, 0.0, distance to it).
    """
    p = _as_path(path)
    q = np.asarray(xy, dtype=np.float64)[:2]
    start_index = int(min(max(start_index, 0), len(p) - 1))
    if len(p) - start_index < 2:
        return len(p) - 1, 0.0, float(np.hypot(*(q - p[-1])))
    a = p[start_index:-1]
    e = p[start_index + 1 :] - a
    ee = np.sum(e * e, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(ee > 0, np.sum((q - a) * e, axis=1) / ee, 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * e - q, axis=1)
    k = int(np.argmin(d))
    return start_index + k, float(t[k]), float(d[k])


def lookahead_point(path: FloatArray, xy: FloatArray, lookahead_m: float, seg: int, t: float) -> FloatArray:
    """The first point on the path after (seg, t) at distance ``lookahead_m`` from ``xy``.

    Walks the segments from the robot's projection and intersects the lookahead circle with the
    first segment that leaves it; if the whole remaining path is inside the circle, the path's end.
    """
    p = _as_path(path)
    q = np.asarray(xy, dtype=np.float64)[:2]
    for i in range(seg, len(p) - 1):
        a = p[i] + (t * (p[i + 1] - p[i]) if i == seg else 0.0)
        b = p[i + 1]
        if np.hypot(*(b - q)) < lookahead_m:
            continue
        # |a + s (b - a) - q| = L, the larger root s in [0, 1] (a is inside or on the circle)
        d = b - a
        f = a - q
        qa = float(d @ d)
        if qa <= 0:
            continue
        qb = 2.0 * float(f @ d)
        qc = float(f @ f) - lookahead_m**2
        disc = max(qb * qb - 4.0 * qa * qc, 0.0)
        s = (-qb + math.sqrt(disc)) / (2.0 * qa)
        return a + min(max(s, 0.0), 1.0) * d
    return p[-1].copy()


def pursuit_curvature(pose: FloatArray, point: FloatArray) -> float:
    """Curvature of the arc through the robot (tangent to its heading) and ``point``: 2 y / L^2."""
    dx, dy = float(point[0] - pose[0]), float(point[1] - pose[1])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x_r, y_r = c * dx + s * dy, -s * dx + c * dy  # carrot in the robot frame
    l2 = x_r * x_r + y_r * y_r
    return 0.0 if l2 <= 1e-12 else 2.0 * y_r / l2


def remaining_length(path: FloatArray, seg: int, t: float) -> float:
    """Path length [m] from the point (seg, t) to the end."""
    p = _as_path(path)
    if seg >= len(p) - 1:
        return 0.0
    seglen = np.linalg.norm(np.diff(p[seg:], axis=0), axis=1)
    return float((1.0 - t) * seglen[0] + seglen[1:].sum())


# ---------------------------------------------------------------------------------- controller
class PurePursuit:
    """Stateful shell: remembers the progress along the path and the last speed (adaptive lookahead).

    ``compute(pose, path, clearance_m=...)`` returns a :class:`ControlCommand`. ``clearance_m`` is the
    free distance around the robot (e.g. the nearest scan return minus the robot radius, or a
    costmap distance transform at the pose); ``inf`` disables the obstacle regulation.
    """

    def __init__(self, config: PurePursuitConfig | None = None) -> None:
        self.config = config or PurePursuitConfig()
        self._path: FloatArray | None = None
        self._seg = 0
        self._last_v = 0.0

    @property
    def segment_index(self) -> int:
        """Progress along the followed path: the index i of the segment path[i] -> path[i+1] the robot was
        last projected onto (0 before the first ``compute`` on a path; it never runs back except to a clearly
        closer earlier segment)."""
        return self._seg

    @property
    def path(self) -> FloatArray | None:
        """A copy of the path being followed (None before one is set)."""
        return None if self._path is None else self._path.copy()

    def reset(self) -> None:
        """Forget the progress and the last speed (call on a new episode)."""
        self._path, self._seg, self._last_v = None, 0, 0.0

    def set_path(self, path: FloatArray) -> None:
        """Follow a new path from its start (progress restarts)."""
        self._path = _as_path(path).copy()
        self._seg = 0

    def compute(
        self, pose: FloatArray, path: FloatArray | None = None, *, clearance_m: float = math.inf
    ) -> ControlCommand:
        cfg = self.config
        if path is not None and (self._path is None or not np.array_equal(path, self._path)):
            self.set_path(path)
        if self._path is None:
            raise ValueError("no path: pass one to compute() or call set_path() first")
        p = self._path
        x = np.asarray(pose, dtype=np.float64).reshape(-1)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        seg, t, cross = project_onto_path(p, x[:2], self._seg)
        # progress never goes back, except to a clearly closer earlier segment (e.g. after recovery)
        seg_all, t_all, cross_all = project_onto_path(p, x[:2], 0)
        if cross_all < cross - 0.1:
            seg, t, cross = seg_all, t_all, cross_all
        self._seg = seg
        remaining = remaining_length(p, seg, t)
        goal_dist = float(np.hypot(*(p[-1] - x[:2])))
        if goal_dist <= cfg.goal_tolerance_m:
            self._last_v = 0.0
            return ControlCommand(0.0, 0.0, p[-1].copy(), 0.0, 0.0, cross, remaining, "arrived")

        lookahead = min(max(abs(self._last_v) * cfg.lookahead_time_s, cfg.min_lookahead_m), cfg.max_lookahead_m)
        carrot = lookahead_point(p, x[:2], lookahead, seg, t)
        bearing = float(wrap_angle(math.atan2(carrot[1] - x[1], carrot[0] - x[0]) - x[2]))
        kappa = pursuit_curvature(x, carrot)

        if abs(bearing) > cfg.rotate_to_heading_threshold_rad:
            # rotate in place toward the carrot
            omega = float(np.clip(cfg.rotate_gain * bearing, -cfg.max_angular_radps, cfg.max_angular_radps))
            self._last_v = 0.0
            return ControlCommand(0.0, omega, carrot, kappa, lookahead, cross, remaining, "rotate")

        v = cfg.max_linear_mps
        # curvature regulation: v *= r / r_min for tight arcs
        radius = math.inf if abs(kappa) < 1e-9 else 1.0 / abs(kappa)
        if radius < cfg.regulated_min_radius_m:
            v *= radius / cfg.regulated_min_radius_m
        # obstacle proximity regulation: v *= clearance / d_scaling
        if cfg.obstacle_scaling_distance_m > 0 and clearance_m < cfg.obstacle_scaling_distance_m:
            v *= max(clearance_m, 0.0) / cfg.obstacle_scaling_distance_m
        v = max(v, cfg.regulated_min_linear_mps)
        # goal approach regulation: v *= s_remaining / d_approach (never below the approach floor)
        approach = max(remaining, goal_dist)
        if approach < cfg.approach_distance_m:
            v = min(v, max(cfg.max_linear_mps * approach / cfg.approach_distance_m, cfg.min_approach_linear_mps))
        v = min(v, cfg.max_linear_mps)
        omega = v * kappa  # omega = v kappa keeps the robot on the pursuit arc
        if abs(omega) > cfg.max_angular_radps:  # saturate both to keep the curvature
            scale = cfg.max_angular_radps / abs(omega)
            v, omega = v * scale, omega * scale
        self._last_v = v
        return ControlCommand(float(v), float(omega), carrot, kappa, lookahead, cross, remaining, "track")

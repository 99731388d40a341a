"""Analytic 2D lidar for the kinematic backend: World.ray_cast and World.clearance in numba.

:class:`FastRayCaster` gives the same distances as :meth:`World.ray_cast` (same formulas, float64) from
precomputed segment/cylinder arrays, after culling every segment and cylinder that is out of range or
(for a convex polygon seen from outside) back-facing.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.worlds import World

FloatArray = NDArray[np.float64]
# (segments (S, 4) ax ay bx by of every polygon edge, CCW; each segment's polygon (S,); polygon count;
# cylinders (C, 3) x y r): the arrays every kernel here reads
Scene = tuple[FloatArray, NDArray[np.int64], int, FloatArray]


# ----------------------------------------------------------------------------- numba kernels
@numba.njit(cache=True, inline="always")
def _seg_dist2(seg: FloatArray, j: int, px: float, py: float) -> float:
    """Squared distance from (px, py) to segment j (the closest point clamped to the segment)."""
    ax = seg[j, 0]
    ay = seg[j, 1]
    ex = seg[j, 2] - ax
    ey = seg[j, 3] - ay
    ee = max(ex * ex + ey * ey, 1e-18)
    u = min(max(((px - ax) * ex + (py - ay) * ey) / ee, 0.0), 1.0)
    qx = px - (ax + u * ex)
    qy = py - (ay + u * ey)
    return qx * qx + qy * qy


@numba.njit(cache=True, inline="always")
def _cull(
    cx0: float,
    cy0: float,
    spread: float,
    max_range: float,
    scene: Scene,
) -> tuple[NDArray[np.int64], int, NDArray[np.int64], int]:
    """(active segments, their count, active cylinders, their count) for rays from origins all within
    ``spread`` of (cx0, cy0) (spread 0: one origin). An edge is culled as back-facing only when (cx0, cy0)
    is more than ``spread`` inside its line and its polygon is seen from outside by every origin (some edge
    has (cx0, cy0) more than ``spread`` beyond its line; a polygon containing an origin keeps every edge:
    the ray exits), and an edge or cylinder as out of range only when it is more than max_range + spread
    from (cx0, cy0)."""
    seg, seg_poly, n_poly, cyl = scene
    ns = seg.shape[0]
    outside = np.zeros(n_poly, dtype=np.bool_)
    sd = np.empty(ns)
    for j in range(ns):
        ex = seg[j, 2] - seg[j, 0]
        ey = seg[j, 3] - seg[j, 1]
        el = max(math.sqrt(ex * ex + ey * ey), 1e-12)
        sd[j] = (ex * (cy0 - seg[j, 1]) - ey * (cx0 - seg[j, 0])) / el  # signed distance, > 0 inner side (CCW)
        if sd[j] < -spread:
            outside[seg_poly[j]] = True
    active = np.empty(ns, dtype=np.int64)
    na = 0
    reach = max_range + spread
    for j in range(ns):
        if sd[j] > spread and outside[seg_poly[j]]:
            continue
        if _seg_dist2(seg, j, cx0, cy0) > reach * reach:
            continue
        active[na] = j
        na += 1
    nc = cyl.shape[0]
    cact = np.empty(nc, dtype=np.int64)
    nca = 0
    for k in range(nc):
        cx = cyl[k, 0] - cx0
        cy = cyl[k, 1] - cy0
        if math.sqrt(cx * cx + cy * cy) - cyl[k, 2] <= reach:
            cact[nca] = k
            nca += 1
    return active, na, cact, nca


@numba.njit(cache=True, inline="always")
def _first_hit(
    px: float,
    py: float,
    bx: float,
    by: float,
    max_range: float,
    seg: FloatArray,
    active: NDArray[np.int64],
    na: int,
    cyl: FloatArray,
    cact: NDArray[np.int64],
    nca: int,
) -> float:
    """Distance from (px, py) along the unit direction (bx, by) to the first active segment or cylinder, inf
    beyond max_range (the formulas of World.ray_cast)."""
    best = np.inf
    for m in range(na):
        j = active[m]
        ax = seg[j, 0]
        ay = seg[j, 1]
        ex = seg[j, 2] - ax
        ey = seg[j, 3] - ay
        denom = bx * ey - by * ex
        if abs(denom) <= 1e-12:
            continue
        aox = ax - px
        aoy = ay - py
        t = (aox * ey - aoy * ex) / denom
        s = (aox * by - aoy * bx) / denom
        if t >= 0.0 and s >= 0.0 and s <= 1.0 and t < best:
            best = t
    for m in range(nca):
        k = cact[m]
        cx = cyl[k, 0] - px
        cy = cyl[k, 1] - py
        r = cyl[k, 2]
        b = bx * cx + by * cy
        cc = (cx * cx + cy * cy) - r * r
        disc = b * b - cc
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        t1 = b - sq
        t2 = b + sq
        t = t1 if t1 >= 0.0 else (t2 if t2 >= 0.0 else np.inf)
        if t < best:
            best = t
    return best if best <= max_range else np.inf


@numba.njit(cache=True)
def _cast_kernel(
    ox: float,
    oy: float,
    dx: FloatArray,
    dy: FloatArray,
    max_range: float,
    scene: Scene,
) -> FloatArray:
    """Ray i from (ox, oy) along (dx[i], dy[i]), after culling for that one origin."""
    active, na, cact, nca = _cull(ox, oy, 0.0, max_range, scene)
    nb = dx.shape[0]
    out = np.empty(nb)
    for i in range(nb):
        out[i] = _first_hit(ox, oy, dx[i], dy[i], max_range, scene[0], active, na, scene[3], cact, nca)
    return out


@numba.njit(cache=True)
def _cast_multi_kernel(
    ox: FloatArray,
    oy: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    max_range: float,
    scene: Scene,
) -> FloatArray:
    """Ray i from (ox[i], oy[i]) along (dx[i], dy[i]): the formulas of ``_cast_kernel``, with culling that
    holds for every origin: ``_cull`` around the origins' centroid with ``spread`` their largest distance
    from it."""
    nb = dx.shape[0]
    cx0 = 0.0
    cy0 = 0.0
    for i in range(nb):
        cx0 += ox[i]
        cy0 += oy[i]
    cx0 /= max(nb, 1)
    cy0 /= max(nb, 1)
    spread = 0.0
    for i in range(nb):
        spread = max(spread, math.sqrt((ox[i] - cx0) ** 2 + (oy[i] - cy0) ** 2))
    active, na, cact, nca = _cull(cx0, cy0, spread, max_range, scene)
    out = np.empty(nb)
    for i in range(nb):
        out[i] = _first_hit(ox[i], oy[i], dx[i], dy[i], max_range, scene[0], active, na, scene[3], cact, nca)
    return out


@numba.njit(cache=True)
def _cast_poses_kernel(
    poses: FloatArray,
    beam_cos: FloatArray,
    beam_sin: FloatArray,
    offset_x: float,
    max_range: float,
    scene: Scene,
) -> FloatArray:
    """Beam i cast from the sensor at ``poses[i] (+) (offset_x, 0)`` along theta_i + a_i, a_i given by its
    cosine and sine: direction = R(theta_i) (cos a_i, sin a_i)."""
    nb = poses.shape[0]
    ox = np.empty(nb)
    oy = np.empty(nb)
    dx = np.empty(nb)
    dy = np.empty(nb)
    for i in range(nb):
        c = math.cos(poses[i, 2])
        s = math.sin(poses[i, 2])
        ox[i] = poses[i, 0] + c * offset_x
        oy[i] = poses[i, 1] + s * offset_x
        dx[i] = c * beam_cos[i] - s * beam_sin[i]
        dy[i] = s * beam_cos[i] + c * beam_sin[i]
    return _cast_multi_kernel(ox, oy, dx, dy, max_range, scene)


@numba.njit(cache=True)
def clearance_kernel(px: float, py: float, scene: Scene) -> float:
    """Signed distance to the nearest obstacle surface, as World.clearance (negative inside)."""
    seg, seg_poly, n_poly, cyl = scene
    best = np.inf
    inside = np.ones(n_poly, dtype=np.bool_)
    for j in range(seg.shape[0]):
        if (seg[j, 2] - seg[j, 0]) * (py - seg[j, 1]) - (seg[j, 3] - seg[j, 1]) * (px - seg[j, 0]) < 0.0:
            inside[seg_poly[j]] = False
        d = math.sqrt(_seg_dist2(seg, j, px, py))
        if d < best:
            best = d
    contained = n_poly > 0 and bool(inside.any())
    for k in range(cyl.shape[0]):
        cx = px - cyl[k, 0]
        cy = py - cyl[k, 1]
        dc = math.sqrt(cx * cx + cy * cy) - cyl[k, 2]
        if dc <= 0.0:
            contained = True
        if abs(dc) < best:
            best = abs(dc)
    return -best if contained else best


class FastRayCaster:
    """World.ray_cast and World.clearance of one world, ~10x faster (numba, culled)."""

    def __init__(self, world: World) -> None:
        self.world = world
        segs = [np.hstack([p, np.roll(p, -1, axis=0)]) for p in world.polygons]
        self._seg = np.ascontiguousarray(np.vstack(segs) if segs else np.zeros((0, 4)), dtype=np.float64)
        self._seg_poly = np.concatenate(
            [np.full(len(p), i, dtype=np.int64) for i, p in enumerate(world.polygons)] or [np.zeros(0, np.int64)]
        )
        self._n_poly = len(world.polygons)
        self._cyl = np.ascontiguousarray(world.cylinders, dtype=np.float64).reshape(-1, 3)
        self.scene: Scene = (self._seg, self._seg_poly, self._n_poly, self._cyl)

    def ray_cast(self, origin_xy: Any, angles_rad: FloatArray, max_range_m: float) -> FloatArray:
        """Distance along each ray to the first obstacle surface; inf beyond ``max_range_m``."""
        ang = np.asarray(angles_rad, dtype=np.float64).reshape(-1)
        return self.ray_cast_dirs(origin_xy, np.cos(ang), np.sin(ang), max_range_m)

    def ray_cast_dirs(
        self, origin_xy: Any, cos_a: FloatArray, sin_a: FloatArray, max_range_m: float, scene: Scene | None = None
    ) -> FloatArray:
        """Ray i from ``origin_xy`` along (cos_a[i], sin_a[i]); ``scene`` (default this world's) may add
        cylinders, see :meth:`scene_with_cylinders`."""
        ox, oy = float(origin_xy[0]), float(origin_xy[1])
        return _cast_kernel(ox, oy, cos_a, sin_a, float(max_range_m), self.scene if scene is None else scene)

    def scene_with_cylinders(self, extra: FloatArray) -> Scene:
        """This world's scene plus the cylinders ``extra`` (E, 3) x y r (the walkers at one instant);
        the scene itself when there are none."""
        if len(extra) == 0:
            return self.scene
        cyl = np.ascontiguousarray(np.vstack([self._cyl, np.asarray(extra, dtype=np.float64).reshape(-1, 3)]))
        return (self._seg, self._seg_poly, self._n_poly, cyl)

    def ray_cast_multi(
        self, ox: FloatArray, oy: FloatArray, cos_a: FloatArray, sin_a: FloatArray, max_range_m: float
    ) -> FloatArray:
        """Ray i from its own origin (ox[i], oy[i]) along (cos_a[i], sin_a[i]); inf beyond ``max_range_m``."""
        return _cast_multi_kernel(
            np.ascontiguousarray(ox, dtype=np.float64),
            np.ascontiguousarray(oy, dtype=np.float64),
            np.ascontiguousarray(cos_a, dtype=np.float64),
            np.ascontiguousarray(sin_a, dtype=np.float64),
            float(max_range_m),
            self.scene,
        )

    def ray_cast_poses(
        self,
        poses: FloatArray,
        beam_cos: FloatArray,
        beam_sin: FloatArray,
        offset_x_m: float,
        max_range_m: float,
        scene: Scene | None = None,
    ) -> FloatArray:
        """Beam i from a sensor ``offset_x_m`` ahead of ``poses[i]`` (x, y, theta), at the angle whose cosine
        and sine are ``beam_cos[i]``, ``beam_sin[i]`` from its heading; inf beyond ``max_range_m``.
        ``scene`` as in :meth:`ray_cast_dirs`."""
        return _cast_poses_kernel(
            np.ascontiguousarray(poses, dtype=np.float64),
            np.ascontiguousarray(beam_cos, dtype=np.float64),
            np.ascontiguousarray(beam_sin, dtype=np.float64),
            float(offset_x_m),
            float(max_range_m),
            self.scene if scene is None else scene,
        )

    def with_cylinder_radii(self, radii_m: FloatArray) -> FastRayCaster:
        """A caster of the same world with each cylinder's radius replaced (its ``world`` updated too)."""
        r = np.asarray(radii_m, dtype=np.float64).reshape(-1)
        if r.shape != (len(self._cyl),) or not np.all(np.isfinite(r) & (r > 0)):
            raise ValueError(f"need {len(self._cyl)} finite radii > 0, got {radii_m!r}")
        cyl = self._cyl.copy()
        cyl[:, 2] = r
        out = FastRayCaster.__new__(FastRayCaster)
        out.world = dataclasses.replace(self.world, cylinders=cyl)
        out._seg, out._seg_poly, out._n_poly = self._seg, self._seg_poly, self._n_poly
        out._cyl = np.ascontiguousarray(cyl)
        out.scene = (out._seg, out._seg_poly, out._n_poly, out._cyl)
        return out

    def clearance(self, xy: Any) -> float:
        """Signed distance [m] from one point to the nearest obstacle surface (negative inside)."""
        return float(clearance_kernel(float(xy[0]), float(xy[1]), self.scene))

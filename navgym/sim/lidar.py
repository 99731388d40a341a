"""LDS-01 on PyBullet: one ``rayTestBatch`` per scan, then the shared sensor model.

Beams start at the ``base_scan`` origin (SCAN_OFFSET_X_M ahead of base_footprint, SCAN_HEIGHT_M above
the ground, rotated with the body so a tilted robot scans a tilted plane) and are cast with the
obstacles' collision group as their filter mask, so the robot's own housing and the floor never
return. Ray length is ``max_range_m``: as with ``World.ray_cast``, anything beyond reads as no return
(inf), which the sensor model turns into 0.0 with valid = False.

Under a sensing profile with rotation skew each beam is cast from the pose its acquisition time had
(:meth:`PyBulletLidar.beam_rays`: x, y and yaw per beam from the pose track, height and tilt from the
end of the period). Pillar radii drawn per episode are applied to the rays only
(:func:`correct_pillar_ranges`, analytic circles in the scan plane); the physics keeps the nominal
pillars, whose collision shapes would otherwise be rebuilt on every reset.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from navgym.constants import SCAN_HEIGHT_M, SCAN_OFFSET_X_M
from navgym.robot.sensor_models import LidarConfig, lidar_measure
from navgym.sim.scene import SCENE_GROUP

FloatArray = NDArray[np.float64]

SCAN_ORIGIN_M = np.array([SCAN_OFFSET_X_M, 0.0, SCAN_HEIGHT_M])  # base_scan in base_footprint


class PyBulletLidar:
    """Batched ray caster for one client. ``true_ranges`` gives exact distances (inf = no hit)."""

    def __init__(self, client: BulletClient, config: LidarConfig | None = None) -> None:
        self.client = client
        self.config = config or LidarConfig()
        a = self.config.angles_rad
        self._dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)  # (B, 3) in base_scan
        self._span = self._dirs * self.config.max_range_m

    def rays(self, base_pos: FloatArray, base_rot: FloatArray) -> tuple[FloatArray, FloatArray]:
        """World (from, to) arrays (B, 3) for the base_footprint pose (position, rotation matrix)."""
        origin = base_pos + base_rot @ SCAN_ORIGIN_M
        to = origin + self._span @ base_rot.T
        return np.broadcast_to(origin, to.shape), to

    def true_ranges(self, base_pos: FloatArray, base_rot: FloatArray) -> FloatArray:
        """Exact distance from the scan origin to the first obstacle along each beam (inf = none)."""
        fr, to = self.rays(base_pos, base_rot)
        hits = self.client.rayTestBatch(fr.tolist(), to.tolist(), collisionFilterMask=SCENE_GROUP)
        frac = np.fromiter((h[2] if h[0] >= 0 else np.inf for h in hits), dtype=np.float64, count=len(hits))
        return frac * self.config.max_range_m

    def scan(
        self, base_pos: FloatArray, base_rot: FloatArray, rng: np.random.Generator
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """(ranges float32 [m] with 0.0 = no return, valid) as the LDS-01 driver reports them (ideal model)."""
        return lidar_measure(self.true_ranges(base_pos, base_rot), rng, self.config)

    def beam_rays(self, poses: FloatArray, base_pos: FloatArray, base_rot: FloatArray) -> tuple[FloatArray, FloatArray]:
        """World (from, to) (B, 3) of beam i cast from planar pose ``poses[i]`` (x, y, yaw of base_footprint)
        with the height and the roll / pitch of the end pose (``base_pos``, ``base_rot``)."""
        yaw = math.atan2(base_rot[1, 0], base_rot[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        tilt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ base_rot  # Rz(-yaw) R: roll / pitch
        o = tilt @ SCAN_ORIGIN_M
        d = self._span @ tilt.T
        ci, si = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        fr = np.stack([poses[:, 0] + ci * o[0] - si * o[1], poses[:, 1] + si * o[0] + ci * o[1]], axis=1)
        fr = np.column_stack([fr, np.full(len(poses), base_pos[2] + o[2])])
        to = fr + np.stack([ci * d[:, 0] - si * d[:, 1], si * d[:, 0] + ci * d[:, 1], d[:, 2]], axis=1)
        return fr, to

    def cast(self, fr: FloatArray, to: FloatArray) -> FloatArray:
        """Distance from ``fr`` to the first obstacle on each segment fr -> to (inf = none)."""
        hits = self.client.rayTestBatch(fr.tolist(), to.tolist(), collisionFilterMask=SCENE_GROUP)
        frac = np.fromiter((h[2] if h[0] >= 0 else np.inf for h in hits), dtype=np.float64, count=len(hits))
        return frac * np.linalg.norm(to - fr, axis=1)


PILLAR_HIT_TOL_M = 2e-3  # a Bullet hit this close to the analytic nominal circle hit that pillar (prism: 0.01 mm)


@numba.njit(cache=True)
def _circle(ox: float, oy: float, vx: float, vy: float, cx: float, cy: float, r: float) -> tuple[float, float]:
    """(entry, exit) t of o + t v into the circle (c, r); (inf, inf) when missed."""
    qx, qy = ox - cx, oy - cy
    a = vx * vx + vy * vy
    b = vx * qx + vy * qy
    disc = b * b - a * (qx * qx + qy * qy - r * r)
    if disc < 0.0:
        return np.inf, np.inf
    sq = math.sqrt(disc)
    return (-b - sq) / a, (-b + sq) / a


@numba.njit(cache=True)
def _pillar_pass(
    o: FloatArray, v: FloatArray, start: FloatArray, nominal: FloatArray, drawn: FloatArray
) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray]:
    """Per ray: the first nominal circle entered after ``start`` (t_entry, index or -1, t_exit) and the
    entry into the same circle at its drawn radius (inf when the drawn one is missed)."""
    n = o.shape[0]
    t_nom = np.full(n, np.inf)
    k_nom = np.full(n, -1, dtype=np.int64)
    t_exit = np.full(n, np.inf)
    t_same = np.full(n, np.inf)
    for i in range(n):
        for k in range(nominal.shape[0]):
            t_in, t_out = _circle(o[i, 0], o[i, 1], v[i, 0], v[i, 1], nominal[k, 0], nominal[k, 1], nominal[k, 2])
            if start[i] <= t_in < t_nom[i]:
                t_nom[i], k_nom[i], t_exit[i] = t_in, k, t_out
        k = k_nom[i]
        if k >= 0:
            t_in, _ = _circle(o[i, 0], o[i, 1], v[i, 0], v[i, 1], drawn[k, 0], drawn[k, 1], drawn[k, 2])
            if t_in >= start[i]:
                t_same[i] = t_in
    return t_nom, k_nom, t_exit, t_same


@numba.njit(cache=True)
def _first_drawn(o: FloatArray, v: FloatArray, drawn: FloatArray) -> FloatArray:
    """Per ray: the first entry t >= 0 into any drawn circle (inf when none)."""
    out = np.full(o.shape[0], np.inf)
    for i in range(o.shape[0]):
        for k in range(drawn.shape[0]):
            t_in, _ = _circle(o[i, 0], o[i, 1], v[i, 0], v[i, 1], drawn[k, 0], drawn[k, 1], drawn[k, 2])
            if 0.0 <= t_in < out[i]:
                out[i] = t_in
    return out


def correct_pillar_ranges(
    ranges: FloatArray,
    fr: FloatArray,
    to: FloatArray,
    nominal_cyl: FloatArray,
    radii_m: FloatArray,
    cast: Callable[[FloatArray, FloatArray], FloatArray],
    max_range_m: float,
) -> FloatArray:
    """Bullet ranges against the nominal pillars -> ranges against pillars of radii ``radii_m``.

    A beam whose Bullet hit is the analytic entry into a nominal pillar takes the entry into the same
    pillar at its drawn radius (nothing else lies in between); if the drawn pillar is missed (a grazing
    beam on a thinner pillar) the beam is cast again from the nominal pillar's far side. Any beam then
    takes a nearer entry into a drawn pillar (a thicker one it grazes). Circles are in the scan plane."""
    length = np.linalg.norm(to - fr, axis=1)
    v = np.ascontiguousarray((to - fr)[:, :2] / length[:, None])  # xy change per metre of ray
    o = np.ascontiguousarray(fr[:, :2])
    nominal_cyl = np.ascontiguousarray(nominal_cyl, dtype=np.float64)
    drawn = nominal_cyl.copy()
    drawn[:, 2] = radii_m
    r = ranges.copy()
    start = np.zeros(len(r))
    todo = np.arange(len(r))
    for _ in range(len(nominal_cyl) + 1):  # each pass moves a missed beam past one more pillar
        if len(todo) == 0:
            break
        t_nom, k, t_exit, t_same = _pillar_pass(o[todo], v[todo], start[todo], nominal_cyl, drawn)
        with np.errstate(invalid="ignore"):  # inf - inf where neither a Bullet hit nor a pillar
            hit = (k >= 0) & (np.abs(r[todo] - t_nom) <= PILLAR_HIT_TOL_M)
        keep = hit & np.isfinite(t_same)
        r[todo[keep]] = t_same[keep]
        again = hit & ~keep
        redo = todo[again]
        if len(redo) == 0:
            break
        start[redo] = t_exit[again] + 1e-4
        rest = cast(fr[redo] + (to[redo] - fr[redo]) * (start[redo] / length[redo])[:, None], to[redo])
        r[redo] = start[redo] + rest
        todo = redo
    r = np.minimum(r, _first_drawn(o, v, drawn))
    return np.where(r <= max_range_m, r, np.inf)

"""World.raster keeps thin cylinders (every cell a table leg touches), and the given map built from it."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.worlds.given_map import given_map
from navgym.worlds.world import World

RES = 0.05


def _room(cylinders: list[tuple[float, float, float]]) -> World:
    wall = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, -0.9], [-1.0, -0.9]])
    return World("t", (wall,), np.array(cylinders).reshape(-1, 3), bounds=(-1.0, -1.0, 1.0, 1.0))


def _touched_by_supersampling(w: World, occ_shape: tuple[int, int], origin: tuple[float, float], n: int = 40):
    """Cells holding any of n x n sample points inside an obstacle (an oracle independent of the raster code)."""
    h, wd = occ_shape
    off = (np.arange(n) + 0.5) / n * RES
    out = np.zeros(occ_shape, dtype=bool)
    for cx, cy, r in w.cylinders:
        c0, c1 = int((cx - r - origin[0]) // RES), int((cx + r - origin[0]) // RES)
        r0, r1 = int((cy - r - origin[1]) // RES), int((cy + r - origin[1]) // RES)
        for rr in range(max(r0, 0), min(r1, h - 1) + 1):
            for cc in range(max(c0, 0), min(c1, wd - 1) + 1):
                gx, gy = np.meshgrid(origin[0] + cc * RES + off, origin[1] + rr * RES + off)
                out[rr, cc] = bool(np.any(np.hypot(gx - cx, gy - cy) <= r))
    return out


@pytest.mark.parametrize("xy", [(0.013, 0.021), (0.0, 0.0), (0.2249, -0.301), (0.31, 0.47)])
def test_a_thin_leg_is_marked_in_every_cell_it_touches(xy: tuple[float, float]) -> None:
    leg = _room([(xy[0], xy[1], 0.011)])
    occ, origin = leg.raster(RES)
    bare, _ = _room([]).raster(RES)
    marked = occ & ~bare
    oracle = _touched_by_supersampling(leg, occ.shape, origin)
    assert oracle.any() and np.all(marked[oracle])  # every touched cell is occupied
    # and nothing far from the leg: each marked cell's square comes within the radius of its centre
    rc = np.argwhere(marked)
    lo = np.array(origin)[None, :] + rc[:, ::-1] * RES
    near = np.clip(np.array(xy)[None, :], lo, lo + RES) - np.array(xy)[None, :]
    assert np.all(np.hypot(near[:, 0], near[:, 1]) <= 0.011 + 1e-12)


def test_a_leg_between_cell_centres_would_vanish_from_a_centre_sampled_raster() -> None:
    leg = _room([(0.013, 0.021, 0.011)])  # nearest cell centre (0.025, 0.025) is 0.0126 m away
    occ, origin = leg.raster(RES)
    h, wd = occ.shape
    gx, gy = np.meshgrid(origin[0] + (np.arange(wd) + 0.5) * RES, origin[1] + (np.arange(h) + 0.5) * RES)
    centres = leg.contains(np.column_stack([gx.ravel(), gy.ravel()])).reshape(h, wd)
    bare, _ = _room([]).raster(RES)
    assert not np.any(centres & ~bare)  # no centre inside the leg ...
    assert np.sum(occ & ~bare) >= 1  # ... yet the raster holds it


def test_thick_cylinders_are_still_sampled_at_cell_centres() -> None:
    w = _room([(0.3, 0.2, 0.15), (-0.4, 0.5, 0.0354)])  # both thicker than half a 5 cm cell diagonal
    occ, origin = w.raster(RES)
    h, wd = occ.shape
    gx, gy = np.meshgrid(origin[0] + (np.arange(wd) + 0.5) * RES, origin[1] + (np.arange(h) + 0.5) * RES)
    assert np.array_equal(occ, w.contains(np.column_stack([gx.ravel(), gy.ravel()])).reshape(h, wd))


def test_given_map_is_the_fully_observed_raster() -> None:
    w = _room([(0.3, 0.2, 0.15), (0.0, 0.5, 0.012)])
    occ, origin = w.raster(RES)
    g = given_map(w)
    assert g.shape == occ.shape and g.origin_xy == origin and g.resolution_m == RES
    ros = g.to_ros()
    assert np.array_equal(ros == 100, occ) and np.array_equal(ros == 0, ~occ)  # no unknown cell
    for bad in (0.0, -0.05, float("nan"), float("inf"), True, "0.05"):
        with pytest.raises(ValueError, match="resolution_m"):
            given_map(w, bad)  # type: ignore[arg-type]

"""Tour routes for worlds without a hand-made lane pattern: the office floor, and a route generated
through any world's free space (the seeded random rooms).

``route_through`` lays a lattice of visit points over the free space that keeps ``clearance_m`` from
every obstacle, orders them as a serpentine, joins consecutive points by shortest paths on that free
space (Dijkstra over the 8-connected cells, scipy's csgraph) and shortens each path to the fewest
straight legs that keep the clearance (checked on the true geometry with ``World.clearance``).
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from navgym.geometry import FloatArray
from navgym.worlds import World

__all__ = ["farthest_free_point", "office_tour", "route_through"]


def office_tour() -> FloatArray:
    """The ``office`` floor (12 x 8 m, corridor |y| < 0.8, doors 0.9 m): from the west end of the corridor
    into every room through its door, straight through each doorway (perpendicular to the wall, so the
    door jambs stay 0.45 m off the centre line), through the north-west/north-middle connecting door
    (x = -2, y = 3), and back west along the corridor."""
    pts = [
        (-5.0, 0.0),
        (-4.0, 0.0),
        (-4.0, 1.7),  # north-west room through its corridor door (x = -4)
        (-5.0, 2.2),
        (-5.0, 3.0),
        (-3.0, 3.0),
        (-1.0, 3.0),  # through the connecting door into the north-middle room
        (0.5, 2.4),
        (0.5, 1.6),
        (0.5, 0.0),  # back into the corridor through the north-middle door (x = 0.5)
        (1.2, 0.0),
        (1.2, -1.7),  # south-middle room (its table spans x 0..1.5, y -3..-2.2)
        (2.3, -1.6),
        (2.3, -3.3),
        (-0.4, -3.4),
        (-0.4, -1.6),
        (1.2, -1.6),
        (1.2, 0.0),
        (4.5, 0.0),
        (4.5, 1.7),  # north-east room (desk at x 3.5..4.7, y 2.6..3.4)
        (2.9, 1.7),
        (2.9, 3.4),
        (2.9, 1.7),
        (5.3, 1.7),
        (5.3, 3.4),
        (5.3, 1.7),
        (4.5, 1.7),
        (4.5, 0.0),
        (4.8, 0.0),
        (4.8, -1.7),  # south-east room
        (3.7, -2.4),
        (3.7, -3.4),
        (5.4, -3.4),
        (5.4, -2.4),
        (4.8, -1.7),
        (4.8, 0.0),
        (-3.5, 0.0),
        (-3.5, -1.7),  # south-west room (cabinet at x -5.9..-5.3, y -3.9..-2.5)
        (-2.0, -2.4),
        (-2.0, -3.4),
        (-4.6, -3.4),
        (-4.6, -1.7),
        (-3.5, -1.7),
        (-3.5, 0.0),
    ]
    return np.array(pts, dtype=np.float64)


def _free_cells(world: World, clearance_m: float, resolution_m: float) -> tuple[np.ndarray, tuple[float, float]]:
    """Cells whose centre keeps ``clearance_m`` from every obstacle (distance transform of the raster,
    less half a cell's diagonal so that the cell's centre test is conservative)."""
    occ, origin = world.raster(resolution_m)
    dist = ndimage.distance_transform_edt(~occ) * resolution_m
    return dist - resolution_m * np.sqrt(0.5) >= clearance_m, origin


def _leg_clear(world: World, a: FloatArray, b: FloatArray, clearance_m: float) -> bool:
    n = max(2, int(np.ceil(np.hypot(*(b - a)) / 0.02)) + 1)
    return bool(world.clearance(np.linspace(a, b, n)).min() >= clearance_m)


def _shorten(world: World, path: FloatArray, clearance_m: float) -> list[FloatArray]:
    """Greedy line-of-sight shortcut: from each kept point jump to the farthest later point in view."""
    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not _leg_clear(world, path[i], path[j], clearance_m):
            j -= 1
        out.append(path[j])
        i = j
    return out


def route_through(
    world: World,
    start_xy: FloatArray | tuple[float, ...],
    *,
    clearance_m: float = 0.35,
    spacing_m: float = 1.0,
    resolution_m: float = 0.05,
) -> FloatArray:
    """A closed waypoint cycle (K, 2) from (the free cell nearest) ``start_xy`` over the free space reachable:
    visit points every ``spacing_m`` (in a serpentine, rows south to north) joined by shortest paths, every
    leg at least ``clearance_m`` - 0.02 m (cell discretisation) from any obstacle surface."""
    if not (clearance_m > 0 and spacing_m > 0 and resolution_m > 0):
        raise ValueError(
            f"need clearance_m, spacing_m, resolution_m > 0, got {clearance_m}, {spacing_m}, {resolution_m}"
        )
    free, origin = _free_cells(world, clearance_m, resolution_m)
    h, w = free.shape
    s = np.asarray(start_xy, dtype=np.float64)[:2]
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    fr, fc = np.nonzero(free)
    near = np.hypot(origin[0] + (fc + 0.5) * resolution_m - s[0], origin[1] + (fr + 0.5) * resolution_m - s[1])
    if len(near) == 0 or near.min() > 1.0:  # a start closer to a wall than the clearance begins at the nearest cell
        raise ValueError(f"no free space with {clearance_m} m clearance within 1 m of {tuple(s)} in {world.name!r}")
    rc0 = np.array([fr[np.argmin(near)], fc[np.argmin(near)]])
    comp = labels == labels[rc0[0], rc0[1]]
    idx = -np.ones(free.shape, dtype=np.int64)
    idx[comp] = np.arange(int(comp.sum()))
    rows, cols, wts = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = comp[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)]
        b = comp[max(0, dr) :, max(0, dc) : w + min(0, dc) or None][: a.shape[0], : a.shape[1]]
        ia = idx[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)]
        ib = idx[max(0, dr) :, max(0, dc) : w + min(0, dc) or None][: a.shape[0], : a.shape[1]]
        m = a & b
        rows.append(ia[m])
        cols.append(ib[m])
        wts.append(np.full(int(m.sum()), np.hypot(dr, dc)))
    n = int(comp.sum())
    g = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    rr, cc = np.nonzero(comp)
    centres = np.column_stack([origin[0] + (cc + 0.5) * resolution_m, origin[1] + (rr + 0.5) * resolution_m])
    # visit points: the free cell nearest each lattice node (within half a spacing), serpentine order
    xmin, ymin, xmax, ymax = (float(v) for v in world.bounds)
    visits: list[int] = [int(idx[rc0[0], rc0[1]])]
    ys = np.arange(ymin + spacing_m / 2, ymax, spacing_m)
    for k, y in enumerate(ys):
        xs = np.arange(xmin + spacing_m / 2, xmax, spacing_m)
        for x in xs if k % 2 == 0 else xs[::-1]:
            d = np.hypot(centres[:, 0] - x, centres[:, 1] - y)
            j = int(np.argmin(d))
            if d[j] <= 0.5 * spacing_m and j not in visits:
                visits.append(j)
    visits.append(visits[0])  # close the cycle
    route: list[FloatArray] = [centres[visits[0]]]
    for a, b in itertools.pairwise(visits):
        _, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
        chain = [b]
        while chain[-1] != a:
            chain.append(int(pred[chain[-1]]))
        route.extend(_shorten(world, centres[chain[::-1]], clearance_m - 0.02)[1:])
    pts = np.array(route[:-1])  # the cycle closes back on its first point
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
    return pts[keep]


def farthest_free_point(
    world: World,
    waypoints: FloatArray,
    start_xy: FloatArray | tuple[float, ...],
    *,
    margin_m: float = 0.2,
    resolution_m: float = 0.05,
) -> tuple[float, float]:
    """The point of the free space reachable from ``start_xy`` (centre ``margin_m`` from obstacles) that is
    farthest from every leg of the closed cycle ``waypoints``: a goal the tour never drives to."""
    wp = np.asarray(waypoints, dtype=np.float64)
    legs = np.concatenate([np.linspace(a, b, 50) for a, b in zip(wp, np.roll(wp, -1, axis=0), strict=True)])
    free, origin = _free_cells(world, margin_m, resolution_m)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    s = np.asarray(start_xy, dtype=np.float64)[:2]
    fr, fc = np.nonzero(free)
    if len(fr) == 0:
        raise ValueError(f"{world.name!r} has no free space with {margin_m} m clearance")
    xy = np.column_stack([origin[0] + (fc + 0.5) * resolution_m, origin[1] + (fr + 0.5) * resolution_m])
    k = int(np.argmin(np.hypot(xy[:, 0] - s[0], xy[:, 1] - s[1])))
    mine = labels[fr, fc] == labels[fr[k], fc[k]]
    d, _ = cKDTree(legs).query(xy[mine])
    best = xy[mine][int(np.argmax(d))]
    return float(best[0]), float(best[1])

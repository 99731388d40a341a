"""A World from an occupancy map: simulate in a user's own map (``world="map:path/to/map.yaml"``).

Occupied cells become walls: runs of occupied cells in a row are merged with identical runs in the rows
above into axis-aligned rectangles (convex polygons, as :class:`World` wants), so a map_server map of a
lab floor becomes a few hundred boxes rather than one per cell. Unknown cells (-1) are walls too by
default (fail closed: the robot cannot drive into space nobody mapped); ``unknown="free"`` opens them.
Pillars (cylindrical landmarks) may be listed in the map YAML under ``pillars: [[x, y, radius], ...]``
or in a side file ``<map>.pillars.yaml`` holding that list; a start pose under ``start: [x, y, theta]``,
else the free cell furthest from any obstacle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from navgym.constants import ROBOT_RADIUS_M
from navgym.worlds.world import World

__all__ = ["MAP_PREFIX", "occupied_rectangles", "world_from_cells", "world_from_map"]

MAP_PREFIX = "map:"
OCCUPIED_AT = 65  # ROS occupancy percent at and above which a cell is a wall (map_server's 0.65 default)


def occupied_rectangles(occupied: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of ``occupied`` (rows x cols) exactly with disjoint rectangles
    (row0, col0, row1, col1), end-exclusive: row runs merged upward while the same run continues."""
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupied must be 2-D, got shape {occ.shape}")
    done: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (col0, col1) -> first row
    for r in range(occ.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if r < occ.shape[0]:
            padded = np.concatenate([[False], occ[r], [False]])
            edges = np.flatnonzero(padded[1:] != padded[:-1])
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)}
        for run in list(open_runs):
            if run not in runs:
                done.append((open_runs.pop(run), run[0], r, run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    return done


def world_from_cells(
    cells: NDArray[np.integer[Any]],
    resolution_m: float,
    origin_xy: tuple[float, float],
    *,
    name: str = "map",
    pillars: Any = (),
    unknown: str = "occupied",
    start: Any = None,
) -> World:
    """A World from ROS occupancy values (H x W, row 0 at ``origin_xy`` = the bottom; -1 unknown, 0..100)."""
    v = np.asarray(cells)
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"cells must be a non-empty 2-D array, got shape {v.shape}")
    if unknown not in ("occupied", "free"):
        raise ValueError(f"unknown must be 'occupied' or 'free', got {unknown!r}")
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")
    wall = (v >= OCCUPIED_AT) | ((v < 0) & (unknown == "occupied"))
    ox, oy = float(origin_xy[0]), float(origin_xy[1])
    res = float(resolution_m)
    polys = []
    for r0, c0, r1, c1 in occupied_rectangles(wall):
        x0, y0, x1, y1 = ox + c0 * res, oy + r0 * res, ox + c1 * res, oy + r1 * res
        polys.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    cyl = np.asarray(pillars if pillars is not None else (), dtype=np.float64).reshape(-1, 3)
    h, w = v.shape
    bounds = (ox, oy, ox + w * res, oy + h * res)
    if start is None:
        free = ~wall
        free[[0, -1], :] = free[:, [0, -1]] = False  # the map's edge is not known to be open
        if not free.any():
            raise ValueError(f"map {name!r} has no free cell to start in")
        clear = distance_transform_edt(free) * res
        r, c = np.unravel_index(int(np.argmax(clear)), clear.shape)
        start = (ox + (c + 0.5) * res, oy + (r + 0.5) * res, 0.0)
    start_t = tuple(float(x) for x in np.asarray(start, dtype=np.float64).reshape(-1))
    if len(start_t) != 3:
        raise ValueError(f"start must be (x, y, theta), got {start!r}")
    world = World(name=name, polygons=tuple(polys), cylinders=cyl, bounds=bounds, default_start=start_t)
    if not world.is_free(start_t[:2], ROBOT_RADIUS_M):
        raise ValueError(f"start {start_t} of map {name!r} is within ROBOT_RADIUS_M of a wall or outside the map")
    return world


def _pillars_from(meta: dict[str, Any], yaml_path: Path) -> Any:
    side = yaml_path.with_name(yaml_path.stem + ".pillars.yaml")
    if "pillars" in meta and side.exists():
        raise ValueError(f"{yaml_path}: pillars are listed both in the YAML and in {side.name}; keep one")
    if side.exists():
        pillars = yaml.safe_load(side.read_text())
    else:
        pillars = meta.get("pillars", [])
    arr = np.asarray(pillars if pillars is not None else [], dtype=np.float64)
    if arr.size and (arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)) or np.any(arr[:, 2] <= 0)):
        raise ValueError(f"{yaml_path}: pillars must be a list of [x, y, radius > 0], got {pillars!r}")
    return arr.reshape(-1, 3)


def world_from_map(spec: str | Path, *, unknown: str = "occupied") -> World:
    """A World from a map_server map: ``"map:path/to/map.yaml"`` or the YAML path itself."""
    from navgym.slam.map_io import load_map, read_map_yaml  # map I/O lives with the grid it reads into

    path = Path(str(spec)[len(MAP_PREFIX) :] if str(spec).startswith(MAP_PREFIX) else spec)
    meta = read_map_yaml(path)
    grid = load_map(path)
    return world_from_cells(
        grid.to_ros(),
        grid.resolution_m,
        grid.origin_xy,
        name=f"{MAP_PREFIX}{path}",
        pillars=_pillars_from(meta, path),
        unknown=unknown,
        start=meta.get("start"),
    )

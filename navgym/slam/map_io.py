"""ROS map_server map files: a PGM (P5) image plus a YAML description, as Nav2's map_io.cpp.

Saving follows Nav2's map_saver in trinary mode: a cell with 0 <= v <= rint(100 free_thresh) is
written 254 (free), v >= rint(100 occupied_thresh) is 0 (occupied), anything else (unknown -1 or
in between) 205. Image row 0 is the TOP of the map, i.e. grid row H-1 (fact sheet section 8.1).
Loading follows Nav2's loadMapFromFile: shade = pixel / maxval, occ = 1 - shade (shade if negate);
``trinary``: occ > occupied_thresh -> 100, occ < free_thresh -> 0, else -1; ``scale``: the same
outside the thresholds and rint(100 (occ - free) / (occupied - free)) between; ``raw``:
round(255 shade) if in 0..100 else -1. A saved trinary map reloads losslessly as {-1, 0, 100}.
PGM (P5/P2) is read and written in numpy (``navgym.slam.map_image``); other image formats with Pillow if present.

Map files come from elsewhere (a colleague, a download), so loading fails closed: the image must lie
inside the YAML's folder (unless the caller allows otherwise), only regular files under a size cap are
read (never a device or a FIFO), the declared raster is capped before anything is allocated, YAML
aliases are refused (no "billion laughs" expansion), and every bad value is a ValueError naming the
file and the key. Saving writes temporary files and renames them into place, so a failure leaves no
partial map behind.
"""

from __future__ import annotations

import logging
import math
import reprlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.map_image import (  # the image half of the map files; read_pgm/write_pgm importable from here
    MAX_IMAGE_BYTES,
    MAX_MAP_CELLS,
    atomic_write_all,
    pgm_bytes,
    read_capped,
    read_image,
    read_pgm,
    write_pgm,
)

logger = logging.getLogger(__name__)

__all__ = ["MAX_IMAGE_BYTES", "MAX_MAP_CELLS", "MAX_YAML_BYTES", "load_map", "read_pgm", "save_map", "write_pgm"]

FREE_PIXEL = 254
OCCUPIED_PIXEL = 0
UNKNOWN_PIXEL = 205
# Pixel 205 reads as occ = 50/255 = 0.19608; a YAML free_thresh above that (Nav2's saver writes its
# 0.25 default) makes a loader read unknown as FREE. Like ROS 1's map_saver (and TurtleBot3's
# map.yaml) we write at most 0.196 so that 254 / 205 / 0 reload as free / unknown / occupied.
UNKNOWN_READ_FREE_THRESH = 0.196

MAX_YAML_BYTES = 1 << 20  # a map YAML is a dozen lines

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60


# ------------------------------------------------------------------------------------------ save
def save_map(
    grid: OccupancyGrid, yaml_path: str | Path, *, occupied_thresh: float = 0.65, free_thresh: float = 0.25
) -> Path:
    """Write ``<stem>.pgm`` and the YAML at ``yaml_path`` (trinary mode); returns the YAML path.

    Cells are classified with ``free_thresh`` / ``occupied_thresh`` (Nav2 map_saver rule); the YAML
    records ``occupied_thresh`` and min(free_thresh, 0.196) so that the file reloads losslessly. Both
    files are written to temporaries and renamed into place: a failure leaves no partial file and
    keeps any previous map there unchanged.
    """
    if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
        raise ValueError(f"need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh}, {occupied_thresh}")
    yaml_path = Path(yaml_path)
    if yaml_path.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"yaml_path must end in .yaml or .yml, got {yaml_path}")
    pgm_path = yaml_path.with_suffix(".pgm")
    v = grid.to_ros().astype(np.int64)  # row 0 = bottom
    free_int = int(np.rint(free_thresh * 100.0))
    occ_int = int(np.rint(occupied_thresh * 100.0))
    img = np.full(v.shape, UNKNOWN_PIXEL, dtype=np.uint8)
    known = (v >= 0) & (v <= 100)
    img[known & (v >= occ_int)] = OCCUPIED_PIXEL
    img[known & (v <= free_int)] = FREE_PIXEL  # Nav2 tests "free" first
    meta = {
        "image": pgm_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution_m),
        "origin": [float(grid.origin_xy[0]), float(grid.origin_xy[1]), 0.0],
        "negate": 0,
        "occupied_thresh": float(occupied_thresh),
        "free_thresh": min(float(free_thresh), UNKNOWN_READ_FREE_THRESH),
    }
    files = {
        pgm_path: pgm_bytes(img[::-1]),  # image row 0 = top = grid row H-1
        yaml_path: yaml.safe_dump(meta, sort_keys=False, default_flow_style=None).encode("utf-8"),
    }
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_all(files)
    logger.info("saved map %s (%d x %d)", yaml_path, v.shape[1], v.shape[0])
    return yaml_path


# ------------------------------------------------------------------------------------------ load
def _cells_from_occ(
    occ: NDArray[np.float64],
    opaque: NDArray[np.bool_],
    mode: str,
    shade: NDArray[np.float64],
    occupied_thresh: float,
    free_thresh: float,
) -> NDArray[np.int64]:
    """Nav2 loadMapFromFile per-pixel rule, vectorised."""
    if mode == "raw":
        pct = np.round(shade * 255.0)
        return np.where((pct >= 0) & (pct <= 100), pct, -1).astype(np.int64)
    out = np.full(occ.shape, -1, dtype=np.int64)
    if mode == "scale":
        ramp = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        out = np.where(opaque, ramp, -1).astype(np.int64)
        out[opaque & (occ < free_thresh)] = 0
        out[opaque & (occ > occupied_thresh)] = 100
        return out
    out[occ < free_thresh] = 0
    out[occ > occupied_thresh] = 100
    return out


# ------------------------------------------------------------------------------------------ load
class _MapYAMLLoader(yaml.SafeLoader):
    """SafeLoader without aliases: a map YAML needs none, and ``*a`` nests that print exponentially
    large (a "billion laughs" file) are refused while composing instead of expanded later."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"alias *{event.anchor} not allowed in a map YAML", event.start_mark
            )
        return super().compose_node(parent, index)


def _parse_yaml(yaml_path: Path) -> dict[str, Any]:
    text = read_capped(yaml_path, MAX_YAML_BYTES, "map YAML")
    try:
        meta = yaml.load(text, Loader=_MapYAMLLoader)  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as exc:
        raise ValueError(f"{yaml_path}: invalid map YAML: {exc}") from exc
    except RecursionError as exc:
        raise ValueError(f"{yaml_path}: invalid map YAML: nested too deeply") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{yaml_path}: expected a mapping, got {type(meta).__name__}")
    for key in ("image", "resolution", "origin", "occupied_thresh", "free_thresh"):
        if key not in meta:
            raise ValueError(f"{yaml_path}: missing key {key!r}")
    return meta


def read_map_yaml(yaml_path: str | Path) -> dict[str, Any]:
    """The map YAML's mapping, read as :func:`load_map` reads it (size cap, no aliases, required keys
    present), for callers that want its extra keys (e.g. a world's pillars)."""
    return _parse_yaml(Path(yaml_path))


def _finite(value: Any, key: str, src: Path) -> float:
    """A YAML int or float that is finite (bools and strings are refused)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{src}: key {key!r} must be a number, got {_short.repr(value)}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ValueError(f"{src}: key {key!r} must be finite, got {_short.repr(value)}")
    return x


def _image_path(meta: Mapping[str, Any], yaml_path: Path, allow_external_image: bool) -> Path:
    raw = meta["image"]
    if not isinstance(raw, str) or not raw or "\0" in raw:
        raise ValueError(f"{yaml_path}: key 'image' must be a non-empty file name, got {_short.repr(raw)}")
    image = Path(raw)
    if not image.is_absolute():
        image = yaml_path.parent / image
    if not allow_external_image:
        root = yaml_path.parent.resolve()
        real = image.resolve()  # follows symlinks and '..'
        if not real.is_relative_to(root):
            raise ValueError(
                f"{yaml_path}: key 'image' {raw!r} resolves to {real}, outside the YAML's folder {root} "
                "(pass allow_external_image=True to load it)"
            )
    return image


def load_map(
    yaml_path: str | Path,
    config: GridConfig | None = None,
    *,
    allow_external_image: bool = False,
    max_cells: int = MAX_MAP_CELLS,
    max_image_bytes: int = MAX_IMAGE_BYTES,
) -> OccupancyGrid:
    """Read a map_server YAML (+ its image) into an :class:`OccupancyGrid` (row 0 = bottom).

    The image must resolve (symlinks and '..' followed) inside the YAML's folder unless
    ``allow_external_image``; the YAML (at most MAX_YAML_BYTES) and the image (at most
    ``max_image_bytes``) must be regular files; the raster may hold at most ``max_cells`` cells.
    Raises FileNotFoundError for a missing file and ValueError, naming the file and the key, for a
    refused file or a bad value: YAML aliases, a non-finite or non-positive ``resolution``, thresholds
    outside [0, 1] or with ``free_thresh >= occupied_thresh``, a rotated ``origin``, a pixel above maxval.
    """
    yaml_path = Path(yaml_path)
    meta = _parse_yaml(yaml_path)
    origin = meta["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise ValueError(f"{yaml_path}: key 'origin' must have 3 elements [x, y, yaw], got {_short.repr(origin)}")
    ox, oy, yaw = (_finite(x, "origin", yaml_path) for x in origin)
    if not math.isclose(math.remainder(yaw, 2 * math.pi), 0.0, abs_tol=1e-9):
        raise ValueError(f"{yaml_path}: key 'origin' yaw {yaw} is not supported (axis-aligned grids only)")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise ValueError(f"{yaml_path}: key 'mode' must be trinary, scale or raw, got {_short.repr(mode)}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):  # 0, 1, false, true
        raise ValueError(f"{yaml_path}: key 'negate' must be 0 or 1, got {_short.repr(negate)}")
    resolution = _finite(meta["resolution"], "resolution", yaml_path)
    if resolution <= 0:
        raise ValueError(f"{yaml_path}: key 'resolution' must be > 0 [m/cell], got {resolution}")
    thresh = {key: _finite(meta[key], key, yaml_path) for key in ("occupied_thresh", "free_thresh")}
    for key, x in thresh.items():
        if not 0.0 <= x <= 1.0:
            raise ValueError(f"{yaml_path}: key {key!r} must be in [0, 1], got {x}")
    occupied_thresh, free_thresh = thresh["occupied_thresh"], thresh["free_thresh"]
    if free_thresh >= occupied_thresh:
        raise ValueError(
            f"{yaml_path}: key 'free_thresh' ({free_thresh}) must be < 'occupied_thresh' ({occupied_thresh})"
        )
    image = _image_path(meta, yaml_path, allow_external_image)
    shade, alpha = read_image(image, max_cells, max_image_bytes)
    opaque = np.ones(shade.shape, dtype=bool) if alpha is None else alpha >= 1.0
    if mode == "trinary" and alpha is not None:
        shade = (3.0 * shade + alpha) / 4.0  # Nav2 averages (1 - transparency) in as a 4th channel
    occ = shade if negate else 1.0 - shade
    cells = _cells_from_occ(occ, opaque, mode, shade, occupied_thresh, free_thresh)
    return OccupancyGrid.from_array(cells[::-1], resolution, (ox, oy), config)  # top row -> grid row H-1

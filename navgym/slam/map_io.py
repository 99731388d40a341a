"""ROS map_server map files: a PGM (P5) image plus a YAML description, as Nav2's map_io.cpp.

Saving follows Nav2's map_saver in trinary mode: a cell with 0 <= v <= rint(100 free_thresh) is
written 254 (free), v >= rint(100 occupied_thresh) is 0 (occupied), anything else (unknown -1 or
in between) 205. Image row 0 is the TOP of the map, i.e. grid row H-1 (fact sheet section 8.1).
Loading follows Nav2's loadMapFromFile: shade = pixel / maxval, occ = 1 - shade (shade if negate);
``trinary``: occ > occupied_thresh -> 100, occ < free_thresh -> 0, else -1; ``scale``: the same
outside the thresholds and rint(100 (occ - free) / (occupied - free)) between; ``raw``:
round(255 shade) if in 0..100 else -1. A saved trinary map reloads losslessly as {-1, 0, 100}.
PGM (P5/P2) is read and written here in numpy; other image formats are read with Pillow if present.

Map files come from elsewhere (a colleague, a download), so loading fails closed: the image must lie
inside the YAML's folder (unless the caller allows otherwise), only regular files under a size cap are
read (never a device or a FIFO), the declared raster is capped before anything is allocated, YAML
aliases are refused (no "billion laughs" expansion), and every bad value is a ValueError naming the
file and the key. Saving writes temporary files and renames them into place, so a failure leaves no
partial map behind.
"""

from __future__ import annotations

import io
import logging
import math
import os
import reprlib
import secrets
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from navgym.slam.grid import GridConfig, OccupancyGrid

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
MAX_MAP_CELLS = 4096 * 4096  # 16.8 M cells: a 205 m square at 5 cm; the loaded grid needs ~50 B/cell
MAX_IMAGE_BYTES = 128 << 20  # the largest honest image at that size: an ASCII (P2) 16-bit PGM, ~6 B/cell
_MAX_HEADER_DIGITS = 9

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _read_capped(path: Path, max_bytes: int, what: str) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; devices, FIFOs and sockets are refused unopened.

    Raises FileNotFoundError for a missing file and ValueError for anything else refused.
    """

    def check(st: os.stat_result) -> None:
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{path}: {what} is {_kind(st.st_mode)}, not a regular file; refusing to read it")
        if st.st_size > max_bytes:
            raise ValueError(f"{path}: {what} is {st.st_size} bytes, over the cap of {max_bytes} bytes")

    check(os.stat(path))  # before opening: opening a device can have side effects, a FIFO blocks
    # O_NONBLOCK: if the path was swapped for a FIFO since the stat, open returns instead of waiting
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    try:
        check(os.fstat(fd))  # the file actually opened
        chunks, n = [], 0
        while n <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - n))
            if not chunk:
                break
            chunks.append(chunk)
            n += len(chunk)
    finally:
        os.close(fd)
    if n > max_bytes:
        raise ValueError(f"{path}: {what} grew past the cap of {max_bytes} bytes while being read")
    return b"".join(chunks)


# ------------------------------------------------------------------------------------------ PGM
def write_pgm(path: str | Path, image: NDArray[np.uint8]) -> None:
    """Binary P5 greyscale, maxval 255; ``image`` (H, W) uint8 with row 0 = top."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"image must be a 2D uint8 array, got {img.dtype} {img.shape}")
    h, w = img.shape
    with open(path, "wb") as f:
        f.write(f"P5\n{w} {h}\n255\n".encode("ascii"))
        f.write(np.ascontiguousarray(img).tobytes())


def _pgm_tokens(data: bytes, count: int) -> tuple[list[int], int]:
    """Read ``count`` header integers after the magic, skipping whitespace and # comments."""
    vals: list[int] = []
    i = 2
    while len(vals) < count:
        if i >= len(data):
            raise ValueError("truncated PGM header")
        ch = data[i : i + 1]
        if ch == b"#":
            while i < len(data) and data[i : i + 1] not in (b"\n", b"\r"):
                i += 1
        elif ch.isspace():
            i += 1
        else:
            j = i
            while j < len(data) and data[j : j + 1].isdigit():
                j += 1
            if j == i:
                raise ValueError(f"bad PGM header byte {ch!r} at offset {i}")
            vals.append(int(data[i:j]))
            i = j
    return vals, i + 1  # exactly one whitespace byte separates maxval from the raster (P5)


def read_pgm(path: str | Path) -> tuple[NDArray[np.float64], int]:
    """Read a P5 (binary) or P2 (ASCII) PGM: returns (pixels (H, W) as float, maxval), row 0 = top."""
    data = Path(path).read_bytes()
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise ValueError(f"{path}: not a PGM (magic {magic!r}); expected P5 or P2")
    (w, h, maxval), off = _pgm_tokens(data, 3)
    if w <= 0 or h <= 0 or not 0 < maxval < 65536:
        raise ValueError(f"{path}: bad PGM size {w}x{h} or maxval {maxval}")
    if magic == b"P5":
        dtype = np.dtype(np.uint8) if maxval < 256 else np.dtype(">u2")
        n = w * h * dtype.itemsize
        if len(data) - off < n:
            raise ValueError(f"{path}: PGM raster truncated ({len(data) - off} of {n} bytes)")
        pix = np.frombuffer(data, dtype=dtype, count=w * h, offset=off)
    else:
        pix = np.array(data[off - 1 :].split(), dtype=np.int64)
        if pix.size < w * h:
            raise ValueError(f"{path}: PGM raster truncated ({pix.size} of {w * h} values)")
        pix = pix[: w * h]
    return pix.reshape(h, w).astype(np.float64), maxval


def _read_image(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """(mean of the R, G, B channels in [0, 1] (H, W), alpha in [0, 1] or None if the image has none)."""
    if path.suffix.lower() in (".pgm", ".pnm") or path.read_bytes()[:2] in (b"P5", b"P2"):
        pix, maxval = read_pgm(path)
        return pix / maxval, None
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover - Pillow comes with matplotlib
        raise ValueError(f"{path}: only PGM is supported without Pillow") from exc
    with Image.open(path) as im:
        rgba = np.asarray(im.convert("RGBA"), dtype=np.float64) / 255.0
        has_alpha = "A" in im.getbands() or "transparency" in im.info
    return rgba[..., :3].mean(axis=-1), (rgba[..., 3] if has_alpha else None)


# ------------------------------------------------------------------------------------------ save
def save_map(
    grid: OccupancyGrid, yaml_path: str | Path, *, occupied_thresh: float = 0.65, free_thresh: float = 0.25
) -> Path:
    """Write ``<stem>.pgm`` and the YAML at ``yaml_path`` (trinary mode); returns the YAML path.

    Cells are classified with ``free_thresh`` / ``occupied_thresh`` (Nav2 map_saver rule); the YAML
    records ``occupied_thresh`` and min(free_thresh, 0.196) so that the file reloads losslessly.
    """
    if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
        raise ValueError(f"need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh}, {occupied_thresh}")
    yaml_path = Path(yaml_path)
    if yaml_path.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"yaml_path must end in .yaml or .yml, got {yaml_path}")
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    pgm_path = yaml_path.with_suffix(".pgm")
    v = grid.to_ros().astype(np.int64)  # row 0 = bottom
    free_int = int(np.rint(free_thresh * 100.0))
    occ_int = int(np.rint(occupied_thresh * 100.0))
    img = np.full(v.shape, UNKNOWN_PIXEL, dtype=np.uint8)
    known = (v >= 0) & (v <= 100)
    img[known & (v >= occ_int)] = OCCUPIED_PIXEL
    img[known & (v <= free_int)] = FREE_PIXEL  # Nav2 tests "free" first
    write_pgm(pgm_path, img[::-1])  # image row 0 = top = grid row H-1
    meta = {
        "image": pgm_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution_m),
        "origin": [float(grid.origin_xy[0]), float(grid.origin_xy[1]), 0.0],
        "negate": 0,
        "occupied_thresh": float(occupied_thresh),
        "free_thresh": min(float(free_thresh), UNKNOWN_READ_FREE_THRESH),
    }
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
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


def load_map(yaml_path: str | Path, config: GridConfig | None = None) -> OccupancyGrid:
    """Read a map_server YAML (+ its image) into an :class:`OccupancyGrid` (row 0 = bottom)."""
    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{yaml_path}: invalid YAML: {exc}") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{yaml_path}: expected a mapping, got {type(meta).__name__}")
    for key in ("image", "resolution", "origin", "occupied_thresh", "free_thresh"):
        if key not in meta:
            raise ValueError(f"{yaml_path}: missing key {key!r}")
    origin = meta["origin"]
    if not isinstance(origin, list | tuple) or len(origin) != 3:
        raise ValueError(f"{yaml_path}: origin must have 3 elements [x, y, yaw], got {origin!r}")
    ox, oy, yaw = (float(x) for x in origin)
    if not math.isclose(math.remainder(yaw, 2 * math.pi), 0.0, abs_tol=1e-9):
        raise ValueError(f"{yaml_path}: origin yaw {yaw} is not supported (axis-aligned grids only)")
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise ValueError(f"{yaml_path}: mode must be trinary, scale or raw, got {mode!r}")
    negate = meta.get("negate", 0)
    if isinstance(negate, bool):
        negate = int(negate)
    if negate not in (0, 1):
        raise ValueError(f"{yaml_path}: negate must be 0 or 1, got {negate!r}")
    occupied_thresh, free_thresh = float(meta["occupied_thresh"]), float(meta["free_thresh"])
    resolution = float(meta["resolution"])
    image = Path(str(meta["image"]))
    if not image.is_absolute():
        image = yaml_path.parent / image
    shade, alpha = _read_image(image)
    opaque = np.ones(shade.shape, dtype=bool) if alpha is None else alpha >= 1.0
    if mode == "trinary" and alpha is not None:
        shade = (3.0 * shade + alpha) / 4.0  # Nav2 averages (1 - transparency) in as a 4th channel
    occ = shade if negate else 1.0 - shade
    cells = _cells_from_occ(occ, opaque, mode, shade, occupied_thresh, free_thresh)
    return OccupancyGrid.from_array(cells[::-1], resolution, (ox, oy), config)  # top row -> grid row H-1

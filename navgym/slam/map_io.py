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
def _pgm_bytes(image: NDArray[np.uint8]) -> bytes:
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8 or img.size == 0:
        raise ValueError(f"image must be a non-empty 2D uint8 array, got {img.dtype} {img.shape}")
    h, w = img.shape
    return f"P5\n{w} {h}\n255\n".encode("ascii") + np.ascontiguousarray(img).tobytes()


def _atomic_write_all(files: Mapping[Path, bytes]) -> None:
    """Write each file to a temporary sibling, then rename them all into place (os.replace).

    Any failure before the renames removes the temporaries and leaves the targets as they were.
    """
    tmps: dict[Path, Path] = {}
    try:
        for path, data in files.items():
            tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
            tmps[path] = tmp
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        for path, tmp in tmps.items():
            os.replace(tmp, path)
    finally:
        for tmp in tmps.values():
            tmp.unlink(missing_ok=True)  # gone after a successful replace


def write_pgm(path: str | Path, image: NDArray[np.uint8]) -> None:
    """Binary P5 greyscale, maxval 255; ``image`` (H, W) uint8 with row 0 = top. Atomic (temp + rename)."""
    _atomic_write_all({Path(path): _pgm_bytes(image)})


def _pgm_tokens(data: bytes, count: int, src: Path) -> tuple[list[int], int]:
    """Read ``count`` header integers after the magic, skipping whitespace and # comments."""
    vals: list[int] = []
    i = 2
    while len(vals) < count:
        if i >= len(data):
            raise ValueError(f"{src}: truncated PGM header")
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
                raise ValueError(f"{src}: bad PGM header byte {ch!r} at offset {i}")
            if j - i > _MAX_HEADER_DIGITS:
                raise ValueError(f"{src}: PGM header number at offset {i} has {j - i} digits")
            vals.append(int(data[i:j]))
            i = j
    return vals, i + 1  # exactly one whitespace byte separates maxval from the raster (P5)


def _parse_pgm(data: bytes, src: Path, max_cells: int) -> tuple[NDArray[np.float64], int]:
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise ValueError(f"{src}: not a PGM (magic {magic!r}); expected P5 or P2")
    (w, h, maxval), off = _pgm_tokens(data, 3, src)
    if w <= 0 or h <= 0 or not 0 < maxval < 65536:
        raise ValueError(f"{src}: bad PGM size {w}x{h} or maxval {maxval} (need width, height > 0, 0 < maxval < 65536)")
    if w * h > max_cells:
        raise ValueError(f"{src}: PGM declares {w}x{h} = {w * h} cells, over the cap of {max_cells} (max_cells)")
    if magic == b"P5":
        dtype = np.dtype(np.uint8) if maxval < 256 else np.dtype(">u2")
        n = w * h * dtype.itemsize
        if len(data) - off < n:
            raise ValueError(f"{src}: PGM raster truncated ({len(data) - off} of {n} bytes)")
        pix = np.frombuffer(data, dtype=dtype, count=w * h, offset=off).astype(np.int64)
    else:
        tokens = data[off - 1 :].split(maxsplit=w * h)[: w * h]
        if len(tokens) < w * h:
            raise ValueError(f"{src}: PGM raster truncated ({len(tokens)} of {w * h} values)")
        if not all(t.isdigit() and len(t) <= _MAX_HEADER_DIGITS for t in tokens):
            raise ValueError(f"{src}: P2 raster values must be non-negative integers")
        pix = np.array([int(t) for t in tokens], dtype=np.int64)
    over = pix > maxval
    if np.any(over):
        first = int(np.argmax(over))
        raise ValueError(
            f"{src}: {int(over.sum())} PGM pixels exceed maxval {maxval}, first {int(pix[first])} at "
            f"(row {first // w}, col {first % w})"
        )
    return pix.reshape(h, w).astype(np.float64), maxval


def read_pgm(
    path: str | Path, *, max_cells: int = MAX_MAP_CELLS, max_bytes: int = MAX_IMAGE_BYTES
) -> tuple[NDArray[np.float64], int]:
    """Read a P5 (binary) or P2 (ASCII) PGM: returns (pixels (H, W) as float, maxval), row 0 = top.

    Raises ValueError for a non-regular file, a file over ``max_bytes``, a raster over ``max_cells``,
    a truncated raster or a pixel above maxval.
    """
    path = Path(path)
    return _parse_pgm(_read_capped(path, max_bytes, "PGM image"), path, max_cells)


def _read_image(path: Path, max_cells: int, max_bytes: int) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """(mean of the R, G, B channels in [0, 1] (H, W), alpha in [0, 1] or None if the image has none)."""
    data = _read_capped(path, max_bytes, "map image")
    if path.suffix.lower() in (".pgm", ".pnm") or data[:2] in (b"P5", b"P2"):
        pix, maxval = _parse_pgm(data, path, max_cells)
        return pix / maxval, None
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover - Pillow comes with matplotlib
        raise ValueError(f"{path}: only PGM is supported without Pillow") from exc
    try:
        im = Image.open(io.BytesIO(data))
    except Exception as exc:  # Pillow raises several types for undecodable data
        raise ValueError(f"{path}: not a readable image: {exc}") from exc
    with im:
        w, h = im.size
        if w * h > max_cells:  # checked on the header, before decoding
            raise ValueError(f"{path}: image declares {w}x{h} = {w * h} cells, over the cap of {max_cells}")
        rgba = np.asarray(im.convert("RGBA"), dtype=np.float64) / 255.0
        has_alpha = "A" in im.getbands() or "transparency" in im.info
    return rgba[..., :3].mean(axis=-1), (rgba[..., 3] if has_alpha else None)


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
        pgm_path: _pgm_bytes(img[::-1]),  # image row 0 = top = grid row H-1
        yaml_path: yaml.safe_dump(meta, sort_keys=False, default_flow_style=None).encode("utf-8"),
    }
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_all(files)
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
    text = _read_capped(yaml_path, MAX_YAML_BYTES, "map YAML")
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
    shade, alpha = _read_image(image, max_cells, max_image_bytes)
    opaque = np.ones(shade.shape, dtype=bool) if alpha is None else alpha >= 1.0
    if mode == "trinary" and alpha is not None:
        shade = (3.0 * shade + alpha) / 4.0  # Nav2 averages (1 - transparency) in as a 4th channel
    occ = shade if negate else 1.0 - shade
    cells = _cells_from_occ(occ, opaque, mode, shade, occupied_thresh, free_thresh)
    return OccupancyGrid.from_array(cells[::-1], resolution, (ox, oy), config)  # top row -> grid row H-1

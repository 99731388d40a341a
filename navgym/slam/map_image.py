"""Map image files, read and written fail-closed (split from ``navgym.slam.map_io``, which re-exports
``read_pgm``, ``write_pgm`` and the size caps).

PGM (P5 binary / P2 ASCII) is parsed and written here in numpy; other image formats are read with Pillow if
present. Reads take only regular files under a byte cap (never a device or a FIFO: checked before opening
and again on the opened descriptor) and cap the declared raster before anything is allocated; writes go
to temporary siblings renamed into place, so a failure leaves no partial file.
"""

from __future__ import annotations

import io
import os
import secrets
import stat
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MAX_IMAGE_BYTES",
    "MAX_MAP_CELLS",
    "atomic_write_all",
    "file_kind",
    "pgm_bytes",
    "read_capped",
    "read_image",
    "read_pgm",
    "write_pgm",
]

MAX_MAP_CELLS = 4096 * 4096  # 16.8 M cells: a 205 m square at 5 cm; the loaded grid needs ~50 B/cell
MAX_IMAGE_BYTES = 128 << 20  # the largest honest image at that size: an ASCII (P2) 16-bit PGM, ~6 B/cell
_MAX_HEADER_DIGITS = 9


def file_kind(mode: int) -> str:
    """What a non-regular file is, from its ``st_mode`` (for the refusal message)."""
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


def read_capped(path: Path, max_bytes: int, what: str) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; devices, FIFOs and sockets are refused unopened.

    Raises FileNotFoundError for a missing file and ValueError for anything else refused.
    """

    def check(st: os.stat_result) -> None:
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{path}: {what} is {file_kind(st.st_mode)}, not a regular file; refusing to read it")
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
def pgm_bytes(image: NDArray[np.uint8]) -> bytes:
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8 or img.size == 0:
        raise ValueError(f"image must be a non-empty 2D uint8 array, got {img.dtype} {img.shape}")
    h, w = img.shape
    return f"P5\n{w} {h}\n255\n".encode("ascii") + np.ascontiguousarray(img).tobytes()


def atomic_write_all(files: Mapping[Path, bytes]) -> None:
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
    atomic_write_all({Path(path): pgm_bytes(image)})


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
    return _parse_pgm(read_capped(path, max_bytes, "PGM image"), path, max_cells)


def read_image(path: Path, max_cells: int, max_bytes: int) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """(mean of the R, G, B channels in [0, 1] (H, W), alpha in [0, 1] or None if the image has none)."""
    data = read_capped(path, max_bytes, "map image")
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

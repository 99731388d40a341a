"""Report folders: checked before the work that fills them starts."""

from __future__ import annotations

import tempfile
from pathlib import Path

__all__ = ["writable_dir"]


def writable_dir(path: str | Path) -> Path:
    """Create ``path`` (and its parents) if needed and check that a file can be written in it, so that a
    long run does not fail at its end. Raises ValueError when ``path`` is an existing file, OSError (with
    the folder named) when it cannot be created or written."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is an existing file; give a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        raise OSError(f"output folder {str(out)!r} is not writable: {e.strerror or e}") from e
    return out

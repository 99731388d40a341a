"""Field checks for the frozen config dataclasses' ``__post_init__`` (bottom layer: imports nothing of ours).

One loop instead of one per config: ``check_fields(self, ("a_m", "b_m"), finite_positive, "finite and > 0")``
raises ``ValueError("a_m must be finite and > 0, got -1.0")`` for the first field whose value fails."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any


def check_fields(obj: object, names: Iterable[str], ok: Callable[[Any], bool], allowed: str) -> None:
    """Raise ValueError naming the first of ``names`` whose value on ``obj`` fails ``ok``, with what is
    ``allowed`` and the value (``"{name} must be {allowed}, got {value!r}"``)."""
    for name in names:
        v = getattr(obj, name)
        if not ok(v):
            raise ValueError(f"{name} must be {allowed}, got {v!r}")


def finite_number(v: Any) -> bool:
    """A finite Python int or float (numpy's float64 is a float; a bool passes, as an int)."""
    return isinstance(v, (int, float)) and math.isfinite(v)


def finite_positive(v: Any) -> bool:
    """A finite Python int or float > 0."""
    return finite_number(v) and bool(v > 0)


def finite_nonnegative(v: Any) -> bool:
    """A finite Python int or float >= 0."""
    return finite_number(v) and bool(v >= 0)

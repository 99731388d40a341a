"""Field checks for the frozen config dataclasses' ``__post_init__`` (bottom layer: imports nothing of ours).

One loop instead of one per config: ``check_fields(self, ("a_m", "b_m"), finite_positive, "finite and > 0")``
raises ``ValueError("a_m must be finite and > 0, got -1.0")`` for the first field whose value fails;
``from_mapping`` builds a settings dataclass from an instance or a plain mapping of its fields plus overrides."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar

T = TypeVar("T")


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


def field_names(cls: type) -> frozenset[str]:
    """The field names of a dataclass."""
    return frozenset(f.name for f in dataclasses.fields(cls))


def from_mapping(cls: type[T], base: object, overrides: Mapping[str, Any], *, arg: str, label: str) -> T:
    """``cls(**fields)`` from ``base`` (an instance of ``cls``, a mapping of its fields, or None for the
    defaults) updated with ``overrides``. ValueError for another ``base`` (named as argument ``arg``) and for
    unknown keys (listed with the allowed ones as "unknown {label} setting(s)"); the fields' own checks are
    ``cls.__post_init__``'s."""
    names = field_names(cls)
    if base is None:
        kw: dict[str, Any] = {}
    elif isinstance(base, cls):
        kw = {name: getattr(base, name) for name in names}
    elif isinstance(base, Mapping):
        kw = dict(base)
    else:
        raise ValueError(f"{arg} must be a {cls.__name__}, a mapping of its fields or None, got {base!r}")
    kw.update(overrides)
    bad = sorted(set(kw) - names)
    if bad:
        raise ValueError(f"unknown {label} setting(s) {bad}; allowed: {sorted(names)}")
    return cls(**kw)

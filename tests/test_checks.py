"""navgym.checks: the shared config field check names the first bad field, what is allowed and the value."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from navgym.checks import check_fields, field_names, finite_nonnegative, finite_number, finite_positive, from_mapping


@dataclass
class _Cfg:
    a_m: object = 1.0
    b_m: object = 2.0


def test_first_failing_field_is_named_with_what_is_allowed_and_the_value() -> None:
    check_fields(_Cfg(), ("a_m", "b_m"), finite_positive, "finite and > 0")  # both fine: no raise
    with pytest.raises(ValueError, match=r"^b_m must be finite and > 0, got -2\.0$"):
        check_fields(_Cfg(b_m=-2.0), ("a_m", "b_m"), finite_positive, "finite and > 0")
    with pytest.raises(ValueError, match=r"^a_m must be x, got 0\.0$"):  # the first failing one, in order
        check_fields(_Cfg(a_m=0.0, b_m=-1.0), ("a_m", "b_m"), finite_positive, "x")
    check_fields(_Cfg(a_m=-1.0), ("b_m",), finite_positive, "x")  # only the named fields are checked


@pytest.mark.parametrize(
    ("v", "number", "positive", "nonnegative"),
    [
        (1.5, True, True, True),
        (3, True, True, True),
        (np.float64(2.0), True, True, True),  # a float subclass
        (0.0, True, False, True),
        (-1e-300, True, False, False),
        (math.inf, False, False, False),
        (math.nan, False, False, False),
        ("1.0", False, False, False),
        (None, False, False, False),
        (np.float32(1.0), False, False, False),  # not a Python float: refused (fail closed)
    ],
)
def test_predicates(v: object, number: bool, positive: bool, nonnegative: bool) -> None:
    assert finite_number(v) is number
    assert finite_positive(v) is positive
    assert finite_nonnegative(v) is nonnegative


@dataclass(frozen=True)
class _Settings:
    a_m: float = 1.0
    n: int = 2

    def __post_init__(self) -> None:
        check_fields(self, ("a_m",), finite_positive, "finite and > 0")


def test_from_mapping_takes_an_instance_a_mapping_or_none_with_overrides() -> None:
    assert field_names(_Settings) == {"a_m", "n"}
    assert from_mapping(_Settings, None, {}, arg="s", label="x") == _Settings()
    assert from_mapping(_Settings, {"n": 5}, {}, arg="s", label="x") == _Settings(n=5)
    base = _Settings(a_m=3.0, n=4)
    assert from_mapping(_Settings, base, {"n": 7}, arg="s", label="x") == _Settings(a_m=3.0, n=7)
    assert from_mapping(_Settings, {"a_m": 2.0}, {"a_m": 0.5}, arg="s", label="x").a_m == 0.5  # overrides win
    assert base == _Settings(a_m=3.0, n=4)  # the base is not changed


def test_from_mapping_names_a_bad_base_unknown_keys_and_bad_values() -> None:
    with pytest.raises(ValueError, match=r"^obs must be a _Settings, a mapping of its fields or None, got 3$"):
        from_mapping(_Settings, 3, {}, arg="obs", label="x")
    with pytest.raises(ValueError, match=r"^unknown demo setting\(s\) \['b', 'z'\]; allowed: \['a_m', 'n'\]$"):
        from_mapping(_Settings, {"z": 1}, {"b": 2}, arg="obs", label="demo")
    with pytest.raises(ValueError, match=r"^a_m must be finite and > 0, got -1\.0$"):  # the class's own checks
        from_mapping(_Settings, None, {"a_m": -1.0}, arg="obs", label="x")

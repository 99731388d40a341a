"""Hypothesis fuzzing: garbage scans either work (finite outputs) or raise a clear ValueError."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navgym.slam.grid import OccupancyGrid
from navgym.slam.landmarks import extract_landmarks

SPECIAL = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, 3.5, 1e300, -1e-300, 0.12])
VALUES = st.one_of(SPECIAL, st.floats(allow_nan=True, allow_infinity=True, width=64))


@st.composite
def scans(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    n = draw(st.sampled_from([1, 2, 3, 7, 90, 359, 360, 361, 720]))
    kind = draw(st.sampled_from(["random", "zeros", "max", "nan", "inf", "negative"]))
    if kind == "random":
        ranges = np.array(draw(st.lists(VALUES, min_size=n, max_size=n)), dtype=np.float64)
    else:
        fill = {"zeros": 0.0, "max": 3.5, "nan": np.nan, "inf": np.inf, "negative": -1.0}[kind]
        ranges = np.full(n, fill)
    valid = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    angles = None
    if draw(st.booleans()):
        angles = np.sort(np.array(draw(st.lists(st.floats(-10, 10), min_size=n, max_size=n))))
    return ranges, valid, angles


def _is_clear(err: ValueError) -> bool:
    msg = str(err)
    return any(w in msg for w in ("angles_rad", "shape", "pose", "beams", "ranges"))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scans())
def test_extract_landmarks_never_crashes(scan: tuple[np.ndarray, np.ndarray, np.ndarray | None]) -> None:
    ranges, valid, angles = scan
    try:
        dets = extract_landmarks(ranges, valid, angles_rad=angles)
    except ValueError as err:
        assert _is_clear(err), str(err)
        assert angles is None and len(ranges) != 360  # the only rejected case for well-shaped input
        return
    for d in dets:
        assert np.all(np.isfinite(d.z)) and d.z[0] > 0
        assert np.all(np.isfinite(d.R)) and np.all(np.linalg.eigvalsh(d.R) > 0)


POSES = st.tuples(
    st.floats(-50, 50) | st.sampled_from([np.nan, np.inf, 1e300]),
    st.floats(-50, 50),
    st.floats(-100, 100),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scans(), POSES)
def test_grid_update_never_crashes(
    scan: tuple[np.ndarray, np.ndarray, np.ndarray | None], pose: tuple[float, float, float]
) -> None:
    ranges, valid, angles = scan
    g = OccupancyGrid(3.0, 2.0, 0.05, (-1.5, -1.0))
    try:
        g.update(np.array(pose), ranges, valid, angles_rad=angles)
    except ValueError as err:
        assert _is_clear(err), str(err)
        assert not np.all(np.isfinite(pose)) or (angles is None and len(ranges) != 360)
        return
    c = g.config
    assert np.all(np.isfinite(g.log_odds))
    assert np.all((g.log_odds >= c.l_min_logodds) & (g.log_odds <= c.l_max_logodds))
    assert not np.any(g.log_odds[~g.observed])  # only observed cells change

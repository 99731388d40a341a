"""The blackout harness: scans really are blanked for the stretch asked, the judge reads its inputs right,
and a blackout long enough to lose the pillar grid's alignment ends lost rather than with a second map."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.eval.blackout import BlackoutResult, BlindBackend, run_blackout
from navgym.robot.backend import Twist
from navgym.sim.kinematic import KinematicBackend
from navgym.worlds import make_world


def test_blind_backend_blanks_exactly_the_window() -> None:
    b = BlindBackend(KinematicBackend(make_world("turtlebot3_world"), sensing="ideal"), 0.9, 0.6)
    try:
        f0 = b.reset(seed=0, options={"start": (-2.0, -0.5, 0.0)})
        seen = [bool(f0.valid.any())]
        for _ in range(10):
            seen.append(bool(b.step(Twist(0.0, 0.0), 0.2).valid.any()))
        # stamps 0.0 .. 2.0 s: blind for 0.9 <= t < 1.5 (frames 5, 6, 7)
        assert seen == [True] * 5 + [False] * 3 + [True] * 3
        assert b.blind_frames == 3 and b.world is not None and b.has_ground_truth
    finally:
        b.close()
    with pytest.raises(ValueError, match="duration_s"):
        BlindBackend(b, 0.0, -1.0)


def _result(**kw: object) -> BlackoutResult:
    base = dict(
        seed=0, world="w", backend="kinematic", blackout_s=600.0, error_before_m=0.0, error_end_blackout_m=2.0,
        error_final_m=2.0, recovered_after_s=np.inf, lost_raised=False, relocalisations=0, landmarks=9,
        duplicates=0, spurious=0, collided=False,
    )  # fmt: skip
    return BlackoutResult(**(base | kw))  # type: ignore[arg-type]


def test_the_judge() -> None:
    assert not _result().passed()  # neither re-localised nor flagged
    assert _result(lost_raised=True).passed()
    assert _result(recovered_after_s=12.0).passed() and not _result(recovered_after_s=31.0).passed()
    assert not _result(lost_raised=True, duplicates=1).passed() and not _result(lost_raised=True, spurious=1).passed()


def test_a_long_blackout_on_the_pillar_grid_ends_lost_without_a_second_map() -> None:
    """Five minutes of datasheet odometry (encoders and gyro: 0.24 m of drift after three minutes, 0.40 m
    after five): past a third of the grid's spacing re-localisation is ambiguous; the pipeline must raise
    the lost flag and add no landmark."""
    r = run_blackout(1, backend="kinematic", before_s=30.0, blackout_s=300.0, after_s=30.0, sensing="datasheet")
    assert r.error_end_blackout_m > 0.3  # the blackout really blinded it
    assert r.lost_raised and r.duplicates == 0 and r.spurious == 0 and r.landmarks == 9
    assert r.passed()

"""Scan SLAM with loop closure on a real log (Mines exp2, 63 s, 641 scans; skipped where the data is absent).

The leave-one-out residual needs scans more than 30 s apart, so the whole log is replayed. Measured with
loop closure: ratio 0.61 (SLAM 0.58 m, odometry 0.96 m); before it (filter only) 0.97. The issue's target
(<= 0.5) is not met on this log; the bound below guards what loop closure gained."""

from __future__ import annotations

from pathlib import Path

import pytest

from navgym.eval.replay import replay_log, score_replay
from navgym.replay import read_log

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
EXP2 = REALDATA / "mines" / "exp2.dat"


@pytest.mark.skipif(not EXP2.is_file(), reason="../shared/realdata is not on this machine")
def test_loop_closure_makes_mines_exp2_consistent() -> None:
    log_ = read_log(EXP2)
    res = replay_log(log_)
    assert res.n_closures >= 3
    slam, odom = score_replay(log_, res)
    assert slam.mean_m < 0.75 * odom.mean_m

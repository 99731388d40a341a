"""`navgym replay`: a CARMEN log replays into a report; bad sources and options end in one line, exit 1."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from navgym.cli import main


def _carmen_corridor(path: Path, n: int = 60) -> None:
    """A robot driving 3 m down a 2 m wide corridor (walls at y = +-1), a 180-degree laser, 10 Hz."""
    lines = []
    ang = -math.pi / 2 + np.arange(180) * math.pi / 180
    for k in range(n):
        x, t = 0.05 * k, 0.1 * k
        with np.errstate(divide="ignore"):
            r = np.where(np.abs(np.sin(ang)) > 1e-6, 1.0 / np.abs(np.sin(ang)), 50.0)
        r = np.minimum(r, 50.0)
        ranges = " ".join(f"{v:.3f}" for v in r)
        lines.append(f"FLASER 180 {ranges} {x} 0 0 {x} 0 0 {t} host {t}")
    path.write_text("\n".join(lines) + "\n")


def test_replay_writes_a_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "corridor.log"
    _carmen_corridor(log)
    assert main(["replay", str(log), "--out", str(tmp_path / "rep"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "corridor: 60 scans" in out and "scan-matching SLAM" in out
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert summary["scans"] == 60 and summary["beams"] == 180
    assert (tmp_path / "rep" / "map.pgm").stat().st_size > 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["replay", "/no/such/log"], "'/no/such/log': no such log"),
        (["replay", "LOG", "--rate", "0"], "--rate must be a finite number > 0, got 0.0"),
        (["replay", "LOG", "--mcap", "EXISTS"], "exists; rosbag2 writes a new folder"),
    ],
)
def test_replay_user_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    log = tmp_path / "corridor.log"
    _carmen_corridor(log, 5)
    (tmp_path / "exists").mkdir()
    argv = [str(log) if a == "LOG" else str(tmp_path / "exists") if a == "EXISTS" else a for a in argv]
    assert main([*argv, "--out", str(tmp_path / "rep")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("navgym replay: error:") and message in err[0]

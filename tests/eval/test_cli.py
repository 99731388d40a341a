"""The navgym command: subcommands run headless at small sizes and write what they promise."""

from __future__ import annotations

import pytest

from navgym.cli import main


def test_navigate_writes_its_table(tmp_path, capsys) -> None:
    rc = main(["navigate", "--episodes", "2", "--planners", "astar", "--env", "EKFNavFast-v0", "--out", str(tmp_path)])
    assert rc == 0
    md = (tmp_path / "navigate.md").read_text()
    row = [line for line in md.splitlines() if line.startswith("| astar |")]
    assert len(row) == 1 and "| 2 |" in row[0]
    assert "100%" in row[0]  # two short kinematic episodes in turtlebot3_world are reached


def test_slam_eval_reports_checks(tmp_path) -> None:
    rc = main(["slam-eval", "--seeds", "1", "--minutes", "0.5", "--backend", "kinematic", "--out", str(tmp_path)])
    text = (tmp_path / "slam_eval.md").read_text()
    assert "checks:" in text and "ate_slam<=0.05m=" in text
    assert rc in (0, 1)  # a 30 s tour may not find every landmark; the exit code says whether all checks held
    assert ("FAIL" in text) == (rc == 1)


def test_unknown_subcommand_is_rejected() -> None:
    with pytest.raises(SystemExit):
        main(["teleport"])

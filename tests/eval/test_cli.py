"""The navgym command: subcommands run headless at small sizes and write what they promise."""

from __future__ import annotations

import pytest

from navgym.cli import main


def test_navigate_writes_its_table(tmp_path, capsys) -> None:
    rc = main(["navigate", "--episodes", "2", "--planners", "astar", "--backend", "kinematic", "--out", str(tmp_path)])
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


def test_version_is_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    import navgym

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"navgym {navgym.__version__}"


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], command: str, *needles: str) -> None:
    assert main(argv) == 1, argv
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"navgym {command}: error: ") and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["navigate", "--episodes", "-1"], ["--episodes must be >= 1, got -1"]),
        (["navigate", "--episodes", "0"], ["--episodes must be >= 1, got 0"]),
        (["navigate", "--world", "moon"], ["unknown world 'moon'", "turtlebot3_world"]),
        (["navigate", "--planners", "astar,teleport"], ["unknown planner 'teleport'"]),
        (["navigate", "--planners", " , "], ["--planners is empty"]),
        (["demo", "--world", "moon"], ["unknown world 'moon'"]),
        (["demo", "--minutes", "-2"], ["--minutes must be a finite number > 0, got -2.0"]),
        (["demo", "--minutes", "nan"], ["--minutes must be a finite number > 0"]),
        (["demo", "--goals", "0"], ["--goals must be >= 1, got 0"]),
        (["demo", "--planner-pairs", "-1"], ["--planner-pairs must be >= 0, got -1"]),
        (["slam-eval", "--seeds", "0"], ["--seeds must be >= 1, got 0"]),
        (["slam-eval", "--world", "random-x"], ["unknown world 'random-x'"]),
        (["planners", "--pairs", "-5"], ["--pairs must be >= 1, got -5"]),
        (["planners", "--map-yaml", "/nonexistent/map.yaml"], ["/nonexistent/map.yaml", "no such file"]),
        (["compare", "--agents", "astar,teleporter"], ["unknown agent 'teleporter'", "sb3:PATH"]),
        (["compare", "--agents", "sb3:/nonexistent/model"], ["/nonexistent/model/meta.json", "not found"]),
        (["compare", "--episodes", "-3"], ["--episodes must be >= 1, got -3"]),
        (["compare", "--workers", "0"], ["--workers must be >= 1, got 0"]),
        (["evaluate", "/nonexistent/model"], ["meta.json"]),
        (["evaluate", "/nonexistent/model", "--episodes", "-1"], ["--episodes must be >= 1, got -1"]),
        (["train", "--timesteps", "0"], ["--timesteps must be >= 1, got 0"]),
        (["real", "check", "--scans", "0"], ["--scans must be >= 1, got 0"]),
    ],
)
def test_user_errors_end_with_one_line_and_status_1(
    argv: list[str], needles: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import gymnasium as gym

    def no_make(*args: object, **kwargs: object) -> None:
        raise AssertionError("a user error must be reported before any env is built")

    monkeypatch.setattr(gym, "make", no_make)
    _one_line_error(capsys, argv, argv[0], *needles)


def test_demo_out_is_checked_before_the_tour(
    tmp_path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from navgym.eval import demo

    def no_tour(*args: object, **kwargs: object) -> None:
        raise AssertionError("the tour must not start with a bad --out")

    monkeypatch.setattr(demo, "run_tour", no_tour)
    a_file = tmp_path / "report.md"
    a_file.write_text("not a folder")
    _one_line_error(capsys, ["demo", "--out", str(a_file)], "demo", "is an existing file")
    # a folder below a file cannot be created: unwritable
    _one_line_error(capsys, ["demo", "--out", str(a_file / "sub")], "demo", "is not writable", str(a_file / "sub"))
    assert a_file.read_text() == "not a folder"


def test_quiet_prints_the_table_without_logs_or_progress_bars(
    tmp_path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    import logging

    caplog.set_level(logging.DEBUG)
    assert main(["planners", "--pairs", "2", "--out", str(tmp_path), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert "| map | planner |" in out and (tmp_path / "planners.md").exists()
    assert "planners:" not in err and "it/s" not in err  # no tqdm bar
    assert not [r for r in caplog.records if r.name.startswith("navgym") and r.levelno < logging.WARNING]
    assert logging.getLogger("navgym").level == logging.WARNING
    logging.getLogger("navgym").setLevel(logging.NOTSET)


def test_logs_go_through_tqdm_write_so_they_never_split_a_bar(monkeypatch: pytest.MonkeyPatch) -> None:
    import logging
    import sys

    import tqdm.std

    from navgym import cli

    written: list[str] = []

    def fake_write(cls: object, s: str, file: object = None, end: str = "\n", nolock: bool = False) -> None:
        written.append(s)

    monkeypatch.setattr(tqdm.std.tqdm, "write", classmethod(fake_write))
    console = logging.StreamHandler(sys.stderr)
    root = logging.getLogger()
    root.addHandler(console)
    try:
        with cli._logging(cli._parser().parse_args(["navigate"])):
            logging.getLogger("navgym.eval.test").info("a log line during a bar")
    finally:
        root.removeHandler(console)
        logging.getLogger("navgym").setLevel(logging.NOTSET)
    assert any("a log line during a bar" in s for s in written)

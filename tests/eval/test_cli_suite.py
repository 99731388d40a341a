"""``navgym scenarios`` and ``navgym compare --suite`` on the command line: listings, one rendered episode,
one-line user errors with status 1 before anything runs, and a small real suite run."""

from __future__ import annotations

import json

import pytest

from navgym.cli import main
from navgym.scenarios import get_scenario, list_scenarios


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> None:
    assert main(argv) == 1, argv
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"navgym {argv[0]}: error: "), err
    for n in needles:
        assert n in err, (n, err)


def test_scenarios_lists_every_family_with_version_sizes_seeds_and_settings(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "held-out seeds" in lines[0] and "world (W x H)" in lines[0] and "max steps" in lines[0]
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:-1]] for ln in lines[2:] if ln}
    assert list(rows) == list(list_scenarios())
    for name, cells in rows.items():
        sc = get_scenario(name)
        version, size, train, test, steps, sensing, map_given = cells[:7]
        assert version == str(sc.version) and test == "[9000, 10000)" and train == "[0, 9000)"
        assert steps == str(sc.settings.max_steps) and sensing == "datasheet" and map_given == str(sc.map_given)
        assert size.endswith(" m") and " x " in size
    assert rows["unknown"][6] == "False" and rows["office"][1] == "15-20 x 10-13 m"


def test_scenarios_renders_one_episode_headless(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "sub" / "crowd.png"
    assert main(["scenarios", "--family", "crowd", "--seed", "9002", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    ep = get_scenario("crowd").episode(9002)
    assert "crowd/v1/9002 (held-out seed)" in out and f"{len(ep.extras['pedestrians'])} pedestrians" in out
    assert f"goal ({ep.goal[0]:.2f}, {ep.goal[1]:.2f})" in out and str(png) in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["scenarios", "--family", "tb3", "--seed", "17"]) == 0  # no --png: described only
    assert "tb3/v1/17 (train seed)" in capsys.readouterr().out
    assert main(["scenarios", "--family", "office"]) == 0  # default: the first held-out seed
    assert "office/v1/9000 (held-out seed)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["scenarios", "--family", "kitchen"], ["unknown scenario 'kitchen'", "office"]),
        (["scenarios", "--png", "x.png"], ["--seed and --png need --family"]),
        (["scenarios", "--family", "tb3", "--seed", "-1"], ["seed must be an integer >= 0, got -1"]),
        (["compare", "--suite", "--families", "office,kitchen"], ["unknown scenario 'kitchen'", "tb3"]),
        (["compare", "--suite", "--families", ","], ["--families is empty"]),
        (["compare", "--families", "office"], ["--families: only with --suite"]),
        (["compare", "--episodes-per-family", "3"], ["--episodes-per-family: only with --suite"]),
        (["compare", "--suite", "--episodes", "3"], ["--episodes-per-family, not --episodes"]),
        (["compare", "--suite", "--episodes-per-family", "0"], ["--episodes-per-family must be >= 1, got 0"]),
        (["compare", "--suite", "--agents", "dijkstra", "--reference", "astar"], ["reference agent 'astar'"]),
        (["compare", "--suite", "--agents", "astar,teleporter"], ["unknown agent 'teleporter'"]),
        (["compare", "--suite", "--seed", "-2"], ["--seed must be >= 0"]),
        (["compare", "--suite", "--episodes-per-family", "1001"], ["1000 held-out seeds"]),
        (["compare", "--model", "models/ppo_map"], ["--model: only with --suite"]),
        (["compare", "--suite", "--agents", "astar,ppo-map", "--model", "/nonexistent/m"], ["meta.json and model.zip"]),
        (["compare", "--suite", "--agents", "astar", "--model", "models/ppo_map"], ["'ppo-map' is not among"]),
    ],
)
def test_suite_user_errors_end_with_one_line_and_status_1(
    argv: list[str], needles: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import gymnasium as gym

    def no_make(*args: object, **kwargs: object) -> None:
        raise AssertionError("a user error must be reported before any env is built")

    monkeypatch.setattr(gym, "make", no_make)
    _one_line_error(capsys, argv, *needles)


def test_compare_suite_writes_its_tables(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["compare", "--suite", "--families", "tb3", "--episodes-per-family", "1", "--agents", "astar,gt-astar"]
    assert main([*argv, "--workers", "1", "--out", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "### tb3" in out and "| astar | 1 |" in out and "| gt-astar | 1 |" in out
    assert out.count("(reference)") == 2  # astar's two test columns
    doc = json.loads((tmp_path / "suite.json").read_text())
    assert doc["families"][0]["family"] == "tb3" and doc["per_family"] == 1
    assert (tmp_path / "suite_tb3.png").is_file() and (tmp_path / "episodes.csv").is_file()

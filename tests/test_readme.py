"""The README's Python examples and command lines run as written (headless; the commands at small sizes)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run_in_order() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) >= 2, "the README lost its API tour"
    ns: dict[str, object] = {}
    try:
        for code in blocks:
            exec(compile(code, str(README), "exec"), ns)  # our own documentation
        # the tour's planner-following loop ended an episode: success, without collision
        info = ns["info"]
        assert isinstance(info, dict) and info["is_success"] and not info["collision"]
    finally:
        env = ns.get("env")
        if env is not None:
            env.close()  # type: ignore[attr-defined]


# ---------------------------------------------------------------------------------------------- CLI lines
# Every `navgym ...` line of the README (inline code or a bash block) must parse with today's parser, and
# each subcommand it shows runs once, as written but shrunk by these flags (argparse keeps the last value of
# a repeated option). Optional parts written `[--flag VALUE]` are taken as given; placeholders are filled in.
SMALL_FLAGS: dict[str, list[str]] = {
    "demo": ["--backend", "kinematic", "--minutes", "0.2", "--goals", "1", "--planner-pairs", "2"],
    "slam-eval": ["--seeds", "1", "--minutes", "0.2", "--backend", "kinematic"],
    "navigate": ["--episodes", "1", "--planners", "astar", "--backend", "kinematic"],
    "planners": ["--pairs", "2"],
    "compare": ["--episodes", "1", "--workers", "1"],
    "train": ["--timesteps", "64", "--n-envs", "1"],
    "evaluate": ["--episodes", "1"],
    "replay": [],
    "scenarios": [],
}
OUT_FLAG = {"demo", "planners", "compare", "train", "replay"}  # commands that write a folder: into tmp_path
NOT_RUN = {"real"}  # needs the robot: parsed only


def _readme_cli_lines() -> list[str]:
    text = README.read_text(encoding="utf-8")
    lines = re.findall(r"`(navgym [^`]+)`", text)
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        lines += [ln.split("#")[0].strip() for ln in block.splitlines() if ln.strip().startswith("navgym ")]
    return list(dict.fromkeys(lines))


def _argv(line: str, placeholders: dict[str, str]) -> list[str]:
    import shlex

    words = shlex.split(line.replace("[", " ").replace("]", " "))[1:]
    words = [placeholders.get(w, w) for w in words]
    if "--ray" in words:  # Ray start-up is not what this test is about (tests/eval/test_compare.py covers it)
        i = words.index("--ray")
        del words[i : i + 2]
    return words


def test_readme_cli_lines_parse_and_run_small(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from navgym.cli import _parser, main

    lines = _readme_cli_lines()
    assert len(lines) >= 6, "the README lost its command-line table"
    model = tmp_path / "run"
    placeholders = {"MODEL": str(model), "MAP": str(tmp_path / "demo" / "map.yaml"), "ADDRESS": "local"}
    parser = _parser()
    first: dict[str, list[str]] = {}
    for line in lines:
        argv = _argv(line, placeholders)
        if argv == ["--version"]:  # prints the version and exits 0 by design
            with pytest.raises(SystemExit) as done:
                parser.parse_args(argv)
            assert done.value.code == 0
            continue
        parser.parse_args(argv)  # SystemExit(2) names the unknown option if the README drifted
        first.setdefault(argv[0], argv)
    order = ["demo", "slam-eval", "navigate", "planners", "train", "evaluate", "compare", "replay", "scenarios"]
    for cmd in [c for c in order if c in first]:
        argv = first[cmd] + SMALL_FLAGS[cmd] + (["--out", str(tmp_path / cmd)] if cmd in OUT_FLAG else [])
        if cmd == "train":
            argv += ["--out", str(model)]
        if cmd == "replay" and not (README.parent / argv[1]).exists():  # the real logs are not on every machine
            from tests.eval.test_cli_replay import _carmen_corridor

            _carmen_corridor(tmp_path / "corridor.log", 30)
            argv[1] = str(tmp_path / "corridor.log")
        elif cmd == "replay":
            argv[1] = str(README.parent / argv[1])
        if cmd == "compare" and "--agents" in argv:  # sb3 model paths are relative to the repository root
            i = argv.index("--agents")
            agents = [f"sb3:{README.parent / a[4:]}" if a.startswith("sb3:") else a for a in argv[i + 1].split(",")]
            argv[i + 1] = ",".join(a for a in agents if not a.startswith("sb3:") or Path(a[4:]).is_dir())
        rc = main([*argv, "--quiet"])
        assert rc == 0 or (cmd == "slam-eval" and rc == 1), (line, argv, capsys.readouterr().err)
    assert NOT_RUN | set(SMALL_FLAGS) >= set(first), f"add small flags for {set(first) - set(SMALL_FLAGS)}"

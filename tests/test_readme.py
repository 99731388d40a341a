"""The README's Python examples run as written (headless)."""

from __future__ import annotations

import re
from pathlib import Path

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

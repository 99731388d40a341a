"""Import hygiene: the package and its pure-math parts stay free of heavy/simulator imports."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_import_navgym_imports_neither_pybullet_nor_torch() -> None:
    r = _run(
        "import sys, navgym, gymnasium as gym\n"
        "assert 'EKFNav-v0' in gym.registry and 'TurtleBot3Nav-v0' in gym.registry\n"
        "bad = [m for m in ('pybullet', 'torch', 'stable_baselines3', 'dynamixel_sdk', 'serial') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"import navgym pulled in: {r.stdout.strip()}"


@pytest.mark.parametrize(
    "pkg",
    [
        "navgym.slam",
        "navgym.planners",
        "navgym.control",
        "navgym.geometry",
        "navgym.worlds",
        "navgym.robot.sensor_models",
    ],
)
def test_pure_numpy_packages_never_import_pybullet(pkg: str) -> None:
    # With pybullet blocked, importing any pure package (and every module in it) must still work.
    r = _run(
        "import sys, importlib, pkgutil\n"
        "sys.modules['pybullet'] = None\n"
        "sys.modules['pybullet_utils'] = None\n"
        f"m = importlib.import_module('{pkg}')\n"
        "for info in pkgutil.walk_packages(getattr(m, '__path__', []), m.__name__ + '.'):\n"
        "    importlib.import_module(info.name)\n"
    )
    assert r.returncode == 0, r.stderr

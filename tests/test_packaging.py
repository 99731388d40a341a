"""Install like a library: build the wheel, install it into a fresh venv, run the CLI from outside the repo.

Offline and without reinstalling the dependencies: the wheel is built with this interpreter's setuptools
(no build isolation) and installed with ``--no-deps --no-index`` into a venv whose only view of the
dependencies is a ``.pth`` line naming a shadow of this environment's site-packages: symlinks to every
entry except navgym itself and ``.pth`` files (so the editable install's finder never runs there). The
commands run from a temporary folder with PYTHONPATH unset, so only the installed wheel can answer.

The venv has a fixed path under .venv (removed by `make clean`) and numba's compile cache a folder beside
it (NUMBA_CACHE_DIR); each installed source gets the modification time of the copy the wheel was built
from, so a kernel whose source did not change is not compiled again (numba keys its cache on the source
path and stamp). The venv and the install are new on every run.
"""

from __future__ import annotations

import ast
import fcntl
import importlib.metadata
import importlib.util
import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

import navgym

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "navgym"
_CACHE_NAMES = ("__pycache__",)
_CACHE_SUFFIXES = (".pyc", ".pyo", ".nbi", ".nbc")
TIMEOUT_S = 300  # a hang guard for each command, not a timing


def _source_files() -> set[str]:
    """Every file under navgym/ (wheel-relative posix paths), caches excluded."""
    out = set()
    for p in PACKAGE.rglob("*"):
        if p.is_file() and not any(n in _CACHE_NAMES for n in p.parts) and p.suffix not in _CACHE_SUFFIXES:
            out.add(p.relative_to(ROOT).as_posix())
    return out


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    if proc.returncode != 0:
        pytest.fail(
            f"{' '.join(cmd)} exited {proc.returncode}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"
        )
    return proc


@dataclass(frozen=True)
class Installed:
    wheel: Path
    build_log: str
    python: Path
    navgym: Path  # the console script
    workdir: Path  # a temporary cwd outside the repository
    env: dict[str, str]


def _shadow_site_packages(dest: Path) -> list[Path]:
    """Symlink farms of this interpreter's site-packages without navgym (editable or not) and .pth files."""
    dirs = []
    for i, sp in enumerate(dict.fromkeys([*site.getsitepackages(), sysconfig.get_paths()["purelib"]])):
        sp_path = Path(sp)
        if not sp_path.is_dir():
            continue
        shadow = dest / f"site{i}"
        shadow.mkdir(parents=True)
        for entry in sp_path.iterdir():
            name = entry.name
            if name.endswith(".pth") or name.startswith(("navgym", "__editable__", "__pycache__")):
                continue
            (shadow / name).symlink_to(entry)
        dirs.append(shadow)
    return dirs


@contextmanager
def _install(tmp: Path) -> Iterator[Installed]:
    """Build the wheel from a copy of the sources and install it into a fresh venv."""
    setuptools_version = importlib.metadata.version("setuptools")
    if int(setuptools_version.split(".")[0]) < 77:
        pytest.fail(f"setuptools {setuptools_version} < 77 cannot build the SPDX license; pip install '.[dev]'")
    # build from a copy: setuptools writes build/ and *.egg-info next to the sources, and a stale build/lib
    # in the repository could hide a file missing from the package data
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(
        PACKAGE, src / "navgym", ignore=shutil.ignore_patterns(*_CACHE_NAMES, *(f"*{s}" for s in _CACHE_SUFFIXES))
    )
    dist = tmp / "dist"
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-v",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(dist),
            str(src),
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    (wheel,) = dist.glob("navgym-*.whl")

    # a stable venv path so the numba cache (keyed by source path and stamp) survives between runs
    in_venv = sys.prefix != sys.base_prefix
    cache_root = Path(sys.prefix if in_venv else Path.home() / ".cache") / ".navgym-packaging-test"
    cache_root.mkdir(parents=True, exist_ok=True)
    with open(cache_root / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one run at a time uses the stable venv path
        venv = cache_root / "venv"
        shutil.rmtree(venv, ignore_errors=True)
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=TIMEOUT_S)
        python = venv / "bin" / "python"
        purelib = Path(
            subprocess.run(
                [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                capture_output=True,
                text=True,
                check=True,
                timeout=TIMEOUT_S,
            ).stdout.strip()
        )
        shadows = _shadow_site_packages(tmp / "deps")
        (purelib / "_navgym_test_deps.pth").write_text("".join(f"{d}\n" for d in shadows))
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "--python",
                str(python),
                "install",
                "-q",
                "--no-deps",
                "--no-index",
                str(wheel),
            ],
            check=True,
            capture_output=True,
            timeout=TIMEOUT_S,
        )
        for py in (purelib / "navgym").rglob("*.py"):  # the stamp of the copy the wheel was built from
            copied = src / py.relative_to(purelib)
            if copied.is_file() and copied.read_bytes() == py.read_bytes():
                st = copied.stat()
                os.utime(py, ns=(st.st_atime_ns, st.st_mtime_ns))
        workdir = tmp / "cwd"
        workdir.mkdir()
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
        # one BLAS/OpenMP thread: the suite already runs on both cores (pytest -n 2)
        env.update(
            MPLBACKEND="Agg", PYTHONNOUSERSITE="1", NUMBA_CACHE_DIR=str(cache_root / "numba"), OMP_NUM_THREADS="1"
        )
        env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
        yield Installed(wheel, build.stdout + build.stderr, python, venv / "bin" / "navgym", workdir, env)


def _check_wheel_contents_and_metadata(installed: Installed) -> None:
    with zipfile.ZipFile(installed.wheel) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode().split("\n\n")[0]
        licenses = [n for n in names if "/licenses/" in n]
    missing = sorted(_source_files() - names)
    assert missing == [], f"files under navgym/ missing from the wheel: {missing}"
    for must in ("navgym/py.typed", "navgym/agents/hyperparams/ppo.yml", "navgym/assets/turtlebot3/burger.urdf"):
        assert must in names
    assert [Path(n).name for n in licenses] == ["LICENSE"]
    assert "License-Expression: Apache-2.0" in meta
    assert not re.search(r"^License: ", meta, flags=re.M)  # the deprecated free-text field
    requires = re.findall(r"^Requires-Dist: (.*)$", meta, flags=re.M)
    yourdfpy = [r for r in requires if r.startswith("yourdfpy")]
    assert yourdfpy and all('extra == "dev"' in r for r in yourdfpy), yourdfpy  # tests only
    assert re.search(r"^Requires-Python: (<3\.12,>=3\.10|>=3\.10,<3\.12)$", meta, flags=re.M)
    # no setuptools deprecation (license table, classifiers) or other Python warning while building
    warnings = re.findall(r"\b\w*(?:Deprecation|Backend)Warning\b.*|.*\bdeprecated\b.*", installed.build_log)
    assert warnings == []


def test_license_is_the_apache_2_text() -> None:
    text = (ROOT / "LICENSE").read_text()
    assert text.lstrip().startswith("Apache License\n                           Version 2.0, January 2004")
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert "END OF TERMS AND CONDITIONS" in text
    assert len(text.split()) > 1500  # the full text, not a pointer to it


def test_dev_only_packages_are_never_imported_by_the_package() -> None:
    dev_only = {"yourdfpy", "pytest", "hypothesis"}
    found = []
    for py in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(py.read_text(), str(py))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            found += [f"{py.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] in dev_only]
    assert found == []


def _check_installed_package_is_the_wheel(installed: Installed) -> None:
    out = _run(
        [
            str(installed.python),
            "-c",
            "import importlib.metadata as m, importlib.resources as r, navgym;"
            "print(navgym.__file__); print(m.version('navgym'));"
            "print(r.files('navgym').joinpath('py.typed').is_file())",
        ],
        installed.workdir,
        installed.env,
    ).stdout.split()
    assert Path(out[0]).is_relative_to(installed.python.parents[1]), out  # not the repository's navgym
    assert out[1:] == [importlib.metadata.version("navgym"), "True"]


def _check_version(installed: Installed) -> None:
    out = _run([str(installed.navgym), "--version"], installed.workdir, installed.env)
    assert out.stdout.strip() == f"navgym {importlib.metadata.version('navgym')}"
    with zipfile.ZipFile(installed.wheel) as z:
        meta = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))).decode()
    assert re.search(rf"^Version: {re.escape(navgym.__version__)}$", meta, flags=re.M)  # one source of truth


def _check_demo(installed: Installed) -> None:
    out = installed.workdir / "demo"
    _run(
        [
            str(installed.navgym),
            "demo",
            "--backend",
            "kinematic",
            "--minutes",
            "0.2",
            "--goals",
            "1",
            "--planner-pairs",
            "2",
            "--out",
            str(out),
        ],
        installed.workdir,
        installed.env,
    )
    for name in ("report.md", "map.yaml", "map.pgm", "trajectories.png"):
        assert (out / name).stat().st_size > 0, name


def _check_train(installed: Installed) -> None:
    out = installed.workdir / "run"
    _run(
        [str(installed.navgym), "train", "--timesteps", "2048", "--n-envs", "1", "--out", str(out)],
        installed.workdir,
        installed.env,
    )
    assert (out / "model.zip").stat().st_size > 0
    assert (out / "learning_curve.png").stat().st_size > 0


def test_wheel_installs_and_runs_outside_the_repo(tmp_path: Path) -> None:
    """One test rather than one per command, so that `pytest -n 2` builds and installs the wheel once."""
    with _install(tmp_path) as installed:
        _check_wheel_contents_and_metadata(installed)
        _check_installed_package_is_the_wheel(installed)
        _check_version(installed)
        _check_demo(installed)
        if importlib.util.find_spec("stable_baselines3") is None:
            pytest.skip("all but `navgym train` passed; train needs the rl extra (make test installs it)")
        _check_train(installed)

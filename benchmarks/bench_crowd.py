"""What pedestrians cost the simulators (issue 15), and what the walker code costs without any.

Table 1: ``KinematicBackend.step`` rate (datasheet sensing, 5 Hz steps, driving in a crowd hall) with 0 and
with the episode's walkers, and with 0 walkers on the code before the walkers existed (``BASE_COMMIT``,
extracted with ``git archive``); every figure is timed the same way, in a fresh subprocess of this run,
base and current interleaved (best of ``ROUNDS``); target: current / base >= 0.9 with 0 walkers.
Table 2: the same for ``PyBulletBackend.step``.

Run: ``.venv/bin/python -m benchmarks crowd``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

BASE_COMMIT = "9e6cf47"  # the last commit before the walkers reached the simulators
SEED = 9000  # a held-out crowd episode
N_STEPS = 400
ROUNDS = 5  # interleaved base/current measurements; the best of each is reported

# one timing loop, run by the current code and (in a subprocess) by the base commit's
_LOOP = """
import sys, time
import numpy as np
from navgym.robot.backend import Twist
from navgym.sim.factory import make_backend

def rate(name, world, start, peds, n):
    b = make_backend(name, world)
    opts = {"start": start} if peds is None else {"start": start, "pedestrians": peds}
    rng = np.random.default_rng(0)
    cmds = [Twist(float(v), float(w)) for v, w in zip(rng.uniform(0.0, 0.2, n), rng.uniform(-1.0, 1.0, n))]
    b.reset(seed=0, options=opts)
    for c in cmds[:20]:
        b.step(c, 0.2)
    best = 0.0
    for _ in range(3):
        b.reset(seed=0, options=opts)
        t0 = time.perf_counter()
        for c in cmds:
            if b.step(c, 0.2).collision:
                b.reset(seed=0, options=opts)
        best = max(best, n / (time.perf_counter() - t0))
    b.close()
    return best
"""


def _episode() -> tuple[object, tuple[float, float, float], tuple[object, ...]]:
    from navgym.scenarios import get_scenario

    ep = get_scenario("crowd").episode(SEED, "test")
    start = (float(ep.start[0]), float(ep.start[1]), float(ep.start[2]))
    return ep.world, start, tuple(ep.extras["pedestrians"])


def _base_tree(tmp: str) -> Path | None:
    """The base commit's ``navgym`` package extracted into ``tmp`` (None when git cannot provide it)."""
    root = Path(__file__).resolve().parent.parent
    try:
        tar = subprocess.run(
            ["git", "-C", str(root), "archive", BASE_COMMIT, "navgym"], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return Path(tmp)


def _rate(tree: Path, name: str, n: int, walkers: bool) -> float:
    """Steps/s of the backend ``name`` of the ``navgym`` in ``tree``, in a fresh interpreter: with the
    episode's walkers, or with no ``pedestrians`` option at all (the base commit knows none)."""
    peds = 'ep.extras["pedestrians"]' if walkers else "None"
    code = (
        _LOOP
        + f"""
from navgym.scenarios import get_scenario
ep = get_scenario("crowd").episode({SEED}, "test")
start = tuple(float(v) for v in ep.start)
print(rate({name!r}, ep.world, start, {peds}, {n}))
"""
    )
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, cwd=tree)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    _world, _start, peds = _episode()
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory(prefix="navgym-base-") as tmp:
        tree = _base_tree(tmp)
        for name, n in (("kinematic", N_STEPS), ("pybullet", N_STEPS // 8)):
            base = cur0 = curp = 0.0
            for _ in range(ROUNDS):
                if tree is not None:
                    base = max(base, _rate(tree, name, n, walkers=False))
                cur0 = max(cur0, _rate(here, name, n, walkers=False))
                curp = max(curp, _rate(here, name, n, walkers=True))
            print(f"\n{name}: crowd seed {SEED}, {len(peds)} walkers, {n} steps x 3, best of {ROUNDS} rounds\n")
            print("| code | walkers | steps/s | ratio to base | target |")
            print("|---|---|---|---|---|")
            if tree is not None:
                print(f"| base {BASE_COMMIT} | 0 | {base:.0f} | 1.00 | |")
            r0 = f"{cur0 / base:.2f}" if base else "n/a"
            rp = f"{curp / base:.2f}" if base else "n/a"
            print(f"| current | 0 | {cur0:.0f} | {r0} | >= 0.90 |")
            print(f"| current | {len(peds)} | {curp:.0f} | {rp} | |")


if __name__ == "__main__":
    main()

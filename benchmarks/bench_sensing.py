"""What the sensing profiles cost: ``step`` rate of both simulated backends per profile, as a ratio to
``sensing="ideal"`` measured in the same run (target: "datasheet" <= 1.5x the ideal step on the
kinematic backend, where the sensor models are a large part of a step; the PyBullet step is dominated
by physics). Random (v, omega) commands, reset on collision, in turtlebot3_world (9 pillars) and the
office floor (walls only).

Run: ``.venv/bin/python -m benchmarks sensing``.
"""

from __future__ import annotations

import importlib.util

import numpy as np

from benchmarks._timing import best_rate
from navgym.robot.backend import RobotBackend, Twist
from navgym.sim.factory import make_backend
from navgym.worlds import make_world

PROFILES = ("ideal", "datasheet", "harsh")
TARGET_KINEMATIC = 1.5


def _rate(backend: RobotBackend, n: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    m = 3 * n
    vs, ws = rng.uniform(-0.1, 0.22, m), rng.uniform(-2.0, 2.0, m)
    cmds = iter([Twist(float(v), float(w)) for v, w in zip(vs, ws, strict=True)])
    backend.reset(seed=seed)

    def one() -> None:
        if backend.step(next(cmds), 0.2).collision:
            backend.reset()

    return best_rate(one, n)


def main() -> None:
    names = ["kinematic"] + (["pybullet"] if importlib.util.find_spec("pybullet") else [])
    print("| backend | world | " + " | ".join(f"{p} steps/s" for p in PROFILES) + " | datasheet / ideal cost |")
    print("|---|---|" + "---:|" * len(PROFILES) + "---:|")
    for name in names:
        n = 2000 if name == "kinematic" else 150
        for world in ("turtlebot3_world", "office"):
            rates = {}
            for p in PROFILES:
                b = make_backend(name, make_world(world), sensing=p)
                try:
                    rates[p] = _rate(b, n)
                finally:
                    b.close()
            cost = rates["ideal"] / rates["datasheet"]
            verdict = "" if name != "kinematic" else (" (ok)" if cost <= TARGET_KINEMATIC else " (MISSED)")
            cells = " | ".join(f"{rates[p]:,.0f}" for p in PROFILES)
            print(f"| {name} | {world} | {cells} | {cost:.2f}x{verdict} |")
    print(f"\ntarget: kinematic datasheet step <= {TARGET_KINEMATIC}x the ideal step, same run")


if __name__ == "__main__":
    main()

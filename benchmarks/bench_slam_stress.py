"""The SLAM stress matrix, small: sensing ideal/datasheet/harsh x worlds with and without pillars on the
kinematic backend, 1 seed x 1 simulated minute each (the full matrix is ``navgym slam-eval --matrix``:
5 seeds x 5 minutes x both backends). Prints the matrix table, the issue-11 targets (they are stated for
5-minute tours, so short tours fail the odometry ratios by construction: read them as a smoke check) and
the wall time of each tour (the estimator's cost per step against the PyBullet step is bench_slam_env's).

Run: ``.venv/bin/python -m benchmarks slam_stress``.
"""

from __future__ import annotations

from navgym.eval.stress import STRESS_SENSING, STRESS_WORLDS, matrix_cases, run_matrix
from navgym.eval.stress_report import check_targets, markdown_table, targets_table

MINUTES = 1.0


def main() -> None:
    cases = matrix_cases([0], sensing=STRESS_SENSING, worlds=STRESS_WORLDS, backends=("kinematic",), minutes=MINUTES)
    runs = run_matrix(cases, jobs=1)
    print(f"kinematic backend, seed 0, {MINUTES:g} simulated minute per tour, default SLAM settings\n")
    print(markdown_table(runs))
    print("\n" + targets_table(check_targets(runs)))
    print("\n| sensing | world | tour steps | wall per tour [s] (env build included) |")
    print("|---|---|---|---|")
    for r in runs:
        print(f"| {r.sensing} | {r.world} | {r.steps} | {r.wall_s:.1f} |")


if __name__ == "__main__":
    main()

"""Replay of the real logs (issue 12): consistency of SLAM against odometry, and replay speed against log time.

For each of the 7 logs in ``../shared/realdata`` (skipped when absent): ``replay_source`` (the path
``navgym replay SOURCE`` runs) and ``score_replay`` (the leave-one-out map residual of the SLAM and of the
odometry trajectory over the same scans, ``navgym.eval.consistency``). The speed baseline is the log's own
duration (real time): "x real" = log duration / replay time, wall clock and process CPU time (the machine
is shared; CPU time is what the replay itself cost). Target: ratio <= 0.5 and >= 10x real time on each log.
The ratio is the default residual's (points with no wall near them count only where the other scans observed
their cell); "ratio, cap" scores every such point at the 1 m cap (coverage included), for comparison.

Run: ``.venv/bin/python -m benchmarks replay`` (optionally ``NAVGYM_REALDATA=/path/to/realdata``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from navgym.eval.replay import replay_source, score_replay
from navgym.replay import read_log

REALDATA = Path(os.environ.get("NAVGYM_REALDATA", Path(__file__).resolve().parents[2] / "shared" / "realdata"))
LOGS = ("mines/exp1.dat", "mines/exp2.dat", *(f"cmu_wean/robotdata{i}.log" for i in range(1, 6)))


def main() -> None:
    if not REALDATA.is_dir():
        print(f"no real logs at {REALDATA} (set NAVGYM_REALDATA): nothing to measure")
        return
    print(
        "| log | scans | log [s] | replay wall [s] | replay CPU [s] | x real (wall / CPU) | closures | "
        "residual SLAM [m] | residual odometry [m] | ratio (<= 0.5) | ratio, cap |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for rel in LOGS:
        path = REALDATA / rel
        if not path.exists():
            print(f"| {rel} | missing | | | | | | | | | |")
            continue
        log_ = read_log(path)
        c0 = time.process_time()
        res = replay_source(log_)
        cpu = time.process_time() - c0
        slam, odom = score_replay(log_, res)
        slam_c, odom_c = score_replay(log_, res, unmatched="cap")  # type: ignore[arg-type]
        name = rel.replace("mines/", "mines ").replace("cmu_wean/", "cmu ").rsplit(".", 1)[0]
        print(
            f"| {name} | {len(log_.scans)} | {log_.duration_s:.1f} | {res.elapsed_s:.1f} | {cpu:.1f} | "
            f"{res.speedup:.1f} / {log_.duration_s / cpu:.1f} | {res.n_closures} | {slam.mean_m:.3f} | "
            f"{odom.mean_m:.3f} | {slam.mean_m / odom.mean_m:.2f} | {slam_c.mean_m / odom_c.mean_m:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()

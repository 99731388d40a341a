"""``navgym demo`` smoke test at small size: every report file exists and the numbers are sane."""

from __future__ import annotations

import argparse

import numpy as np
from matplotlib.image import imread

from navgym.eval import demo
from navgym.eval.trajectory_io import read_tum
from navgym.slam.map_io import load_map


def test_demo_writes_the_report(tmp_path) -> None:
    out = tmp_path / "report"
    args = argparse.Namespace(out=str(out), world="turtlebot3_world", backend="kinematic", seed=0, minutes=0.25)
    assert demo.run(args) == 0
    for name in ("trajectories.png", "landmarks.png", "map.png", "nees.png", "last_frame.png"):
        img = imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.std() > 0.01, name  # a real picture, not blank
    grid = load_map(out / "map.yaml")
    assert (out / "map.pgm").read_bytes().startswith(b"P5")
    assert grid.resolution_m == 0.05 and grid.observed.any()
    t_gt, gt = read_tum(out / "gt.tum")
    t_slam, slam = read_tum(out / "slam.tum")
    _, odom = read_tum(out / "odom.tum")
    assert len(gt) == len(slam) == len(odom) == 76 and np.allclose(t_gt, t_slam)
    slam_err = np.sqrt(np.mean(np.sum((slam[:, :2] - gt[:, :2]) ** 2, axis=1)))
    assert slam_err < 0.05
    md = (out / "report.md").read_text()
    assert "| EKF-SLAM |" in md and "| odometry only |" in md and "occupied" in md
    # the table's SLAM ATE (unaligned column) is the one recomputed from the exported trajectories
    row = next(line for line in md.splitlines() if line.startswith("| EKF-SLAM |"))
    assert np.isclose(float(row.split("|")[3]), slam_err, atol=1e-4)

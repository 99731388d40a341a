"""``navgym demo`` smoke test at small size: every report file exists and the numbers are sane."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from navgym.eval import demo
from navgym.eval.demo_navigation import demo_goals
from navgym.eval.trajectory_io import read_tum
from navgym.slam.map_io import load_map

SUCCESS_RADIUS_M = 0.2  # NavEnv's goal_tolerance_m: a leg ends this close to its goal
CELL_M = 0.05  # the shortest length is measured on a 0.05 m raster


def _table(md: str, head: str) -> list[list[str]]:
    """The body rows of the markdown table whose header starts with ``head``, split into cells."""
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(head))
    rows = []
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_demo_writes_the_report(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    from navgym.eval import warmup

    events: list[str] = []  # the planning kernels are compiled before the tour, so no plan time includes it
    warm, tour = warmup.warm_up_kernels, demo.run_tour
    monkeypatch.setattr(warmup, "warm_up_kernels", lambda *a: events.append("warm") or warm(*a))
    monkeypatch.setattr(demo, "run_tour", lambda *a, **k: events.append("tour") or tour(*a, **k))
    out = tmp_path / "report"
    report = demo.run_demo(out, world="turtlebot3_world", backend="kinematic", seed=0, minutes=0.25, planner_pairs=4)
    assert report == out / "report.md"
    assert events[:2] == ["warm", "tour"]
    for name in (
        "trajectories.png",
        "landmarks.png",
        "map.png",
        "nees.png",
        "last_frame.png",
        "navigation.png",
        "planners.png",
    ):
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

    # navigation: one row per goal, in order, each leg consistent with its own numbers
    goals = demo_goals("turtlebot3_world")
    rows = _table(md, "| goal |")
    assert len(rows) == len(goals)
    for k, (cells, goal) in enumerate(zip(rows, goals, strict=True)):
        assert int(cells[0]) == k + 1
        np.testing.assert_allclose([float(v) for v in cells[1].split(",")], goal)
        reached, collision = cells[2], cells[3]
        driven, shortest, spl, time_s, slam_rmse = (float(c) for c in cells[4:9])
        plans, recoveries = int(cells[9]), int(cells[10])
        assert reached == "yes" and collision == "no", cells
        assert 0 < time_s <= demo.MAX_STEPS_PER_GOAL * 0.2 and np.isclose(time_s / 0.2, round(time_s / 0.2))
        # the true path is collision-free, so it is no shorter than the geodesic to the success disc
        assert driven >= shortest - SUCCESS_RADIUS_M - CELL_M, cells
        assert driven <= time_s * 0.22 + 1e-6  # never faster than the TurtleBot3's 0.22 m/s
        # S * l / max(p, l) with S = 1, up to the table's rounding (lengths to 0.005 m, SPL to 0.0005)
        rounding = min(1.0, shortest / driven) * (0.005 / shortest + 0.005 / driven) + 0.0005
        assert abs(spl - min(1.0, shortest / driven)) <= rounding, cells
        assert 0 <= slam_rmse < 0.05 and plans >= 1 and recoveries >= 0
        med, mx = (float(v) for v in cells[11].split("/"))
        assert 0 < med <= mx
    assert f"**{len(goals)} / {len(goals)} goals reached**" in md

    # the planner comparison on the demo's own SLAM map
    planners = _table(md, "| map | planner |")
    slam_rows = {r[1]: r for r in planners if r[0] == "slam_map"}
    assert set(slam_rows) == {"A*", "Dijkstra", "RRT"} and all(int(r[2]) == 4 for r in slam_rows.values())
    assert float(slam_rows["A*"][5]) == 1.0  # the ratio to A* of A* itself
    assert (out / "planners.csv").exists() and (out / "planners_trials.csv").exists()


def test_demo_goals_are_clear_and_reachable_from_the_start() -> None:
    from navgym.eval.demo_navigation import DEMO_GOALS
    from navgym.eval.navigation import shortest_path_length_m
    from navgym.worlds import make_world

    for name in DEMO_GOALS:
        world, goals = make_world(name), demo_goals(name)
        assert np.all(world.clearance(goals) >= 0.28), name  # the comment's promise, from the world geometry
        start = np.asarray(world.default_start[:2])
        for a, b in zip(np.vstack([start, goals[:-1]]), goals, strict=True):  # every leg has a path
            assert np.isfinite(shortest_path_length_m(world, a, b)), (name, a, b)
    assert len(demo_goals("turtlebot3_world", 2)) == 2
    with pytest.raises(ValueError, match="no demo goals"):
        demo_goals("moon")
    with pytest.raises(ValueError, match="n must be"):
        demo_goals("stage", 0)

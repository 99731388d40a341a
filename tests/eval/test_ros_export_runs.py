"""``--mcap`` on ``navgym demo`` and ``navgym navigate``, read back with rosbags: topics, counts, stamps that
only move forward, ``map -> odom -> base_footprint`` composing to the SLAM pose, goals and plans; and the
fail-closed file handling (a bag appears only when complete, nothing is left behind by a run that errors)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from navgym.agents.planner_agent import PlannerAgentConfig
from navgym.eval.ros_export import RosbagRecorder
from navgym.geometry import se2_compose, wrap_angle

TS = get_typestore(Stores.ROS2_HUMBLE)
DEMO_TOPICS = {
    "/scan", "/odom", "/tf", "/tf_static", "/slam_pose", "/map", "/landmarks", "/goal", "/plan", "/ground_truth",
}  # fmt: skip


def _read(bag: Path) -> list[tuple[str, int, Any]]:
    """(topic, log time [ns], message) in the bag's order."""
    with Reader(bag) as reader:
        return [(c.topic, t, TS.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def _se2(tr: Any) -> np.ndarray:
    return np.array([tr.translation.x, tr.translation.y, 2.0 * math.atan2(tr.rotation.z, tr.rotation.w)])


def _pose(p: Any) -> np.ndarray:
    return np.array([p.position.x, p.position.y, 2.0 * math.atan2(p.orientation.z, p.orientation.w)])


def _by_topic(msgs: list[tuple[str, int, Any]]) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    for topic, t, m in msgs:
        out.setdefault(topic, []).append((t, m))
    return out


def _leftovers(folder: Path, name: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}.partial"))


def _check_stamps_and_tf(topics: dict[str, list[tuple[int, Any]]]) -> None:
    """Per topic: log time = header stamp and never decreasing; /scan strictly increasing; every /tf
    composes (map -> odom) (+) (odom -> base_footprint) to the /slam_pose of the same stamp."""
    for name, items in topics.items():
        times = [t for t, _ in items]
        assert all(b >= a for a, b in itertools.pairwise(times)), name
        for t, m in items:
            if name in ("/tf", "/tf_static"):
                stamps = [tr.header.stamp for tr in m.transforms]
            elif name == "/landmarks":
                stamps = [mk.header.stamp for mk in m.markers]
            else:
                stamps = [m.header.stamp]
            assert all(_ns(s) == t for s in stamps), name
    scan_t = np.array([t for t, _ in topics["/scan"]])
    assert np.all(np.diff(scan_t) > 0)
    slam_at = {t: _pose(m.pose.pose) for t, m in topics["/slam_pose"]}
    assert len(slam_at) == len(topics["/tf"])
    for t, m in topics["/tf"]:
        tf = {(tr.header.frame_id, tr.child_frame_id): _se2(tr.transform) for tr in m.transforms}
        assert set(tf) == {("map", "odom"), ("odom", "base_footprint")}
        composed = se2_compose(tf[("map", "odom")], tf[("odom", "base_footprint")])
        np.testing.assert_allclose(composed[:2], slam_at[t][:2], atol=1e-9)
        assert abs(wrap_angle(composed[2] - slam_at[t][2])) < 1e-9


# ---------------------------------------------------------------------------------------------- recorder
def _step(rec: RosbagRecorder, t: float, **kw: Any) -> None:
    rec.add_step(t, scan=np.ones(360), odom_pose=(0.1 * t, 0, 0), slam_pose=(0.1 * t, 0.01, 0.02), **kw)


def test_the_bag_appears_at_its_path_only_when_complete(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    rec = RosbagRecorder(bag)
    _step(rec, 0.0)
    assert not bag.exists() and rec.partial_path.is_dir()  # written under the temporary name
    assert rec.partial_path.parent.name.startswith(".run.partial")
    rec.close()
    assert rec.complete and (bag / "metadata.yaml").is_file() and (bag / "run.mcap").is_file()
    assert _leftovers(tmp_path, "run") == []
    rec.close()  # idempotent
    assert [topic for topic, _t, _m in _read(bag)] == ["/tf_static", "/scan", "/odom", "/tf", "/slam_pose"]
    with Reader(bag) as reader:  # the metadata the writer finished with counts every message written
        assert reader.message_count == sum(rec.counts.values()) == 5


def test_an_error_inside_the_run_leaves_nothing(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    with pytest.raises(ValueError, match=r"must not run backwards: 0.5 s after 1.0 s"), RosbagRecorder(bag) as rec:
        _step(rec, 1.0)
        _step(rec, 0.5)
    assert not bag.exists() and _leftovers(tmp_path, "run") == []
    with pytest.raises(ValueError, match="closed"):
        _step(rec, 2.0)


def test_close_never_overwrites_what_appeared_meanwhile(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    rec = RosbagRecorder(bag)
    _step(rec, 0.0)
    bag.mkdir()  # someone else took the name while the run was recording
    with pytest.raises(FileExistsError, match="appeared while the bag was being written"):
        rec.close()
    assert list(bag.iterdir()) == [] and not rec.complete and _leftovers(tmp_path, "run") == []


def test_slam_pose_covariance_and_goal_changes(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    cov = np.array([[0.04, 0.001, 0.002], [0.001, 0.09, 0.003], [0.002, 0.003, 0.01]])
    goals = [(1.0, 2.0), (1.0, 2.0), (1.0, 2.0, 0.5), (-1.0, 0.0)]
    with RosbagRecorder(bag) as rec:
        for k, g in enumerate(goals):
            _step(rec, 0.2 * k, slam_cov=cov * (k + 1), goal=g)
    topics = _by_topic(_read(bag))
    for k, (_t, m) in enumerate(topics["/slam_pose"]):
        c6 = np.asarray(m.pose.covariance).reshape(6, 6)
        np.testing.assert_array_equal(c6[np.ix_([0, 1, 5], [0, 1, 5])], cov * (k + 1))
        assert np.count_nonzero(c6) == 9  # z, roll, pitch rows stay zero
        assert m.header.frame_id == "map"
    written = [_pose(m.pose) for _t, m in topics["/goal"]]  # the repeated goal is not written again
    np.testing.assert_allclose(written, [[1.0, 2.0, 0.0], [1.0, 2.0, 0.5], [-1.0, 0.0, 0.0]], atol=1e-12)
    with pytest.raises(ValueError, match=r"goal must be a finite \(x, y\)"), RosbagRecorder(tmp_path / "b") as rec:
        _step(rec, 0.0, goal=(1.0, math.nan))


# ---------------------------------------------------------------------------------------------- demo
def test_demo_mcap_holds_the_whole_run(tmp_path: Path) -> None:
    from navgym.eval import demo
    from navgym.eval.demo_navigation import demo_goals
    from navgym.eval.trajectory_io import read_tum

    out, bag = tmp_path / "report", tmp_path / "demo_bag"
    report = demo.run_demo(
        out, backend="kinematic", seed=0, minutes=0.1, goals=2, planner_pairs=0, progress=False, mcap=bag
    )
    md = report.read_text()
    assert f"`{bag}`" in md and "## ROS 2 bag" in md
    topics = _by_topic(_read(bag))
    assert set(topics) == DEMO_TOPICS
    _check_stamps_and_tf(topics)

    # one message per recorded step (the tour's reset + steps, each leg's reset + steps) on the step topics
    _, gt = read_tum(out / "gt.tum")
    _, slam = read_tum(out / "slam.tum")
    lines = md.splitlines()
    head = next(k for k, line in enumerate(lines) if line.startswith("| goal |"))
    rows = [line.strip("|").split("|") for line in itertools.takewhile(lambda x: x.startswith("|"), lines[head + 2 :])]
    assert len(rows) == 2
    leg_steps = [round(float(r[7]) / 0.2) for r in rows]  # the goal table's time [s] / the 0.2 s step
    n = len(gt) + sum(s + 1 for s in leg_steps)
    for name in ("/scan", "/odom", "/tf", "/slam_pose", "/ground_truth"):
        assert len(topics[name]) == n, name
    assert len(topics["/tf_static"]) == 1

    # the tour's part is the tour the report scored: truth and SLAM pose as in gt.tum / slam.tum
    truth = np.array([_pose(m.pose.pose) for _t, m in topics["/ground_truth"][: len(gt)]])
    est = np.array([_pose(m.pose.pose) for _t, m in topics["/slam_pose"][: len(gt)]])
    for mine, tum in ((truth, gt), (est, slam)):
        np.testing.assert_allclose(mine[:, :2], tum[:, :2], atol=1e-8)
        assert np.max(np.abs(wrap_angle(mine[:, 2] - tum[:, 2]))) < 1e-8

    # /map at the lower rate (map_period_s = 1 s): at the first step, then at the first step >= 1 s after the last
    map_t = [t for t, _ in topics["/map"]]
    scan_t = np.array([t for t, _ in topics["/scan"]])
    expected = [int(scan_t[0])]
    while np.any(later := scan_t >= expected[-1] + 10**9):
        expected.append(int(scan_t[later][0]))
    assert map_t == expected and len(map_t) < len(scan_t) / 4
    # /landmarks: on that schedule at the latest, earlier only when the number of landmarks changed
    lm = [(t, sum(mk.ns == "landmarks" for mk in m.markers)) for t, m in topics["/landmarks"]]
    assert lm[0][0] == scan_t[0] and len(lm) < len(scan_t) / 2
    for (ta, na), (tb, nb) in itertools.pairwise(lm):
        due = int(scan_t[scan_t >= ta + 10**9][0]) if np.any(scan_t >= ta + 10**9) else None
        assert (due is not None and tb <= due) and (tb == due or nb != na), (ta, tb, na, nb)
    assert lm[-1][1] >= 1 and any(nb != na for (_ta, na), (_tb, nb) in itertools.pairwise(lm))
    grid = topics["/map"][-1][1]
    assert grid.header.frame_id == "map" and grid.info.resolution == pytest.approx(0.05)
    assert len(grid.data) == grid.info.width * grid.info.height and np.any(np.asarray(grid.data) == 100)

    # goals: the tour's goal, then the demo goals in order; every plan ends at (or next to) the goal it serves
    goal_msgs = [(t, _pose(m.pose)[:2]) for t, m in topics["/goal"]]
    np.testing.assert_allclose([g for _t, g in goal_msgs[1:]], demo_goals("turtlebot3_world", 2), atol=1e-12)
    assert len(topics["/plan"]) >= 2
    reach = PlannerAgentConfig().goal_search_radius_m
    for t, m in topics["/plan"]:
        active = [g for tg, g in goal_msgs if tg <= t][-1]
        assert t > goal_msgs[1][0] and m.header.frame_id == "map"  # no plan during the scripted tour
        end = _pose(m.poses[-1].pose)[:2]
        assert np.hypot(*(end - active)) <= reach, (end, active)
    assert topics["/landmarks"][-1][1].markers[0].action == 3  # DELETEALL, then the landmarks


def test_a_demo_that_errors_leaves_no_bag(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from navgym.eval import demo

    def broken(*_a: Any, **_k: Any) -> Any:
        raise RuntimeError("navigation broke")

    monkeypatch.setattr(demo, "run_goal_sequence", broken)
    bag = tmp_path / "demo_bag"
    with pytest.raises(RuntimeError, match="navigation broke"):
        demo.run_demo(
            tmp_path / "r", backend="kinematic", minutes=0.05, goals=1, planner_pairs=0, progress=False, mcap=bag
        )
    assert not bag.exists() and _leftovers(tmp_path, "demo_bag") == []


# ---------------------------------------------------------------------------------------------- navigate
def test_navigate_mcap_records_every_episode_in_order(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from navgym.cli import main

    bag = tmp_path / "nav_bag"
    argv = ["navigate", "--episodes", "2", "--planners", "astar", "--backend", "kinematic", "--out", str(tmp_path)]
    assert main([*argv, "--mcap", str(bag), "-q"]) == 0
    assert f"rosbag2/MCAP: {bag}" in capsys.readouterr().out
    assert f"rosbag2/MCAP: {bag}" in (tmp_path / "navigate.md").read_text()
    topics = _by_topic(_read(bag))
    assert {"/scan", "/tf", "/slam_pose", "/goal", "/plan", "/ground_truth", "/map"} <= set(topics)
    _check_stamps_and_tf(topics)  # the second episode's clock restarts; the bag's keeps running
    goals = [_pose(m.pose)[:2] for _t, m in topics["/goal"]]
    assert len(goals) == 2 and np.hypot(*(goals[0] - goals[1])) > 0.1  # two seeded episodes, two goals
    # a reset restarts SLAM at the episode's start: the truth jumps there, the bag's time does not go back
    gt_t = np.array([t for t, _ in topics["/ground_truth"]]) * 1e-9
    gap = np.argmax(np.diff(gt_t))
    assert np.diff(gt_t)[gap] == pytest.approx(1.0, abs=1e-6)  # episode_gap_s between the two episodes
    # an existing --mcap path is refused before any episode runs
    assert main([*argv, "--mcap", str(bag)]) == 1
    assert "exists; rosbag2 writes a new folder" in capsys.readouterr().err

"""Log readers: the two real datasets in ../shared/realdata (skipped where absent) and synthetic CARMEN files."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from navgym.replay import read_carmen, read_cmu_wean, read_log, read_mines
from navgym.slam.motion import arc_pose

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
needs_data = pytest.mark.skipif(not REALDATA.is_dir(), reason="../shared/realdata is not on this machine")


@needs_data
@pytest.mark.parametrize(
    ("rel", "scans", "duration_s", "distance_m"),
    [("mines/exp1.dat", 756, 75, 46), ("mines/exp2.dat", 641, 63, 45)],
)
def test_mines_logs_read_as_their_readme_describes(rel: str, scans: int, duration_s: float, distance_m: float) -> None:
    log = read_mines(REALDATA / rel)
    assert len(log.scans) == scans and log.laser.beams == 683 and log.odometry == "ticks"
    assert log.duration_s == pytest.approx(duration_s, abs=1.0)
    assert log.odom_distance_m == pytest.approx(distance_m, abs=1.0)  # integrated from ticks with 0.077 m / 0.165 m
    assert math.degrees(log.laser.fov_rad) == pytest.approx(240.0, abs=0.5)
    frac = np.mean([s.valid.mean() for s in log.scans])
    assert 0.3 < frac < 0.7  # "many beams are 0 in these logs (about half)": no-return is invalid, never 0 m
    assert all(np.all(s.ranges_m[~s.valid] == 0.0) and np.all(s.ranges_m[s.valid] >= 0.02) for s in log.scans)


@needs_data
@pytest.mark.parametrize(("n", "scans"), [(1, 713), (2, 2251), (3, 1241), (4, 600), (5, 954)])
def test_cmu_wean_logs_read_with_their_pose_odometry(n: int, scans: int) -> None:
    log = read_log(REALDATA / "cmu_wean" / f"robotdata{n}.log")
    assert len(log.scans) == scans and log.laser.beams == 180 and log.odometry == "poses"
    assert log.laser_x_m == 0.25
    # readings of 8000 cm and above are no-return, not 80 m walls
    assert max(float(s.ranges_m.max()) for s in log.scans) < 80.0


def test_mines_odometry_is_the_arc_of_the_tick_increments(tmp_path: Path) -> None:
    ranges = " ".join(["1000"] * 683)
    lines = []
    for t, (left, right) in enumerate([(0, 0), (1000, 1100), (2500, 2400)]):
        lines.append(f"{t * 100000} 0 {left} {right} " + " ".join(["0"] * 20) + " " + ranges)
    f = tmp_path / "x.dat"
    f.write_text("\n".join(lines) + "\n")
    log = read_mines(f)
    k = 2 * math.pi / 2000
    x, y, th = arc_pose(0.0, 0.0, 0.0, 1000 * k, 1100 * k, 0.077, 0.165)
    x, y, th = arc_pose(x, y, th, 1500 * k, 1300 * k, 0.077, 0.165)
    np.testing.assert_allclose(log.scans[-1].odom_pose, [x, y, th], atol=1e-12)
    assert log.scans[1].stamp_s == pytest.approx(0.1)
    assert np.all(log.scans[0].ranges_m == np.float32(1.0))


def _flaser(n: int, r: float, pose: tuple[float, float, float], ts: float) -> str:
    x, y, th = pose
    return f"FLASER {n} " + " ".join([f"{r}"] * n) + f" {x} {y} {th} {x} {y} {th} {ts} host {ts}"


@pytest.mark.parametrize("gz", [False, True])
def test_carmen_flaser_plain_and_gzipped(tmp_path: Path, gz: bool) -> None:
    text = "# comment\nODOM 0 0 0 0 0 0 0.0 host 0.0\n" + _flaser(180, 2.5, (1.0, 2.0, 0.5), 0.1) + "\n"
    text += _flaser(180, 90.0, (1.5, 2.0, 0.5), 0.2) + "\n"
    f = tmp_path / ("a.log.gz" if gz else "a.log")
    if gz:
        with gzip.open(f, "wt") as h:
            h.write(text)
    else:
        f.write_text(text)
    log = read_log(f)
    assert len(log.scans) == 2 and log.laser.beams == 180
    assert log.laser.angle_min_rad == pytest.approx(-math.pi / 2)
    assert log.laser.angle_increment_rad == pytest.approx(math.pi / 180)
    np.testing.assert_allclose(log.scans[0].odom_pose, [1.0, 2.0, 0.5])
    assert np.all(log.scans[0].valid) and not np.any(log.scans[1].valid)  # 90 m is past the max range


def test_carmen_robotlaser1_carries_its_own_geometry(tmp_path: Path) -> None:
    n = 361
    line = (
        f"ROBOTLASER1 0 -1.5708 3.1416 0.008727 30.0 0.01 0 {n} " + " ".join(["4.0"] * n) + " 0 "
        "1.1 0.0 0.0 1.0 0.0 0.0 0 0 0 0 0 5.0 host 5.0"
    )
    f = tmp_path / "b.log"
    f.write_text(line + "\n")
    log = read_carmen(f, "ROBOTLASER1")
    assert log.laser.beams == n and log.laser.range_max_m == 30.0
    assert log.laser_x_m == pytest.approx(0.1)
    assert log.scans[0].stamp_s == 5.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("FLASER 3 1 2\n", "malformed FLASER"),
        ("FLASER 2 1 x 0 0 0 0 0 0 1 h 1\n", "ranges"),
        ("ODOM 0 0 0 0 0 0 0 h 0\n", r"no FLASER lines; record types found: \['ODOM'\]"),
        (_flaser(2, 1.0, (0, 0, 0), 2.0) + "\n" + _flaser(2, 1.0, (0, 0, 0), 1.0) + "\n", "earlier than scan 0"),
    ],
)
def test_carmen_bad_input_names_the_line(tmp_path: Path, text: str, match: str) -> None:
    f = tmp_path / "c.log"
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_carmen(f)


def test_cmu_unknown_record_and_missing_file(tmp_path: Path) -> None:
    f = tmp_path / "d.log"
    f.write_text("Q 1 2 3\n")
    with pytest.raises(ValueError, match=r"d.log:1: unknown record 'Q'"):
        read_cmu_wean(f)
    with pytest.raises(ValueError, match="does not exist"):
        read_log(tmp_path / "missing.log")

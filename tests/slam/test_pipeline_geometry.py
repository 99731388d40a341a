"""The SLAM pipeline over scanners other than the LDS-01 (issue 12): a 180-degree and a 240-degree scanner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import LANDMARK_RADIUS_M
from navgym.robot.backend import SensorFrame
from navgym.robot.description import LidarGeometry
from navgym.slam.pipeline import SlamPipeline
from navgym.slam.settings import SlamSettings

HOKUYO = LidarGeometry(683, math.radians(-120.0), math.radians(360.0 / 1024.0), 0.02, 5.6)
SICK_180 = LidarGeometry(180, -math.pi / 2, math.radians(1.0), 0.0, 8.0)
PILLARS = np.array([[1.2, 0.5], [1.0, -0.9], [0.2, 1.4], [-1.2, 0.3]])  # the last one is behind the robot


def _scan(lidar: LidarGeometry, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ranges of ``lidar`` at the origin (heading 0) seeing the pillars (nearest hit per beam), 3 mm noise."""
    a = lidar.angles_rad
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    r = np.full(a.size, np.inf)
    for c in PILLARS:
        b = u @ c
        disc = b**2 - (c @ c - LANDMARK_RADIUS_M**2)
        hit = (disc > 0) & (b > 0)
        r = np.where(hit, np.minimum(r, b - np.sqrt(np.where(hit, disc, 0.0))), r)
    valid = np.isfinite(r)
    return np.where(valid, r + rng.normal(0.0, 0.003, a.size), 0.0).astype(np.float32), valid


@pytest.mark.parametrize("lidar", [SICK_180, HOKUYO], ids=["180beams-180deg", "683beams-240deg"])
def test_landmarks_from_a_partial_field_of_view_are_mapped_where_they_are(lidar: LidarGeometry) -> None:
    """A standing robot: the pillars inside the scanner's field of view are confirmed at their centres
    (the lidar at the base origin here); the one behind it, outside the view, is never mapped."""
    rng = np.random.default_rng(1)
    settings = SlamSettings(deskew="off", scan_match="off", landmark_config={"sensor_offset_xy": (0.0, 0.0)})
    pipe = SlamPipeline(settings, geometry=lidar)
    ticks = np.zeros(2, dtype=np.int64)
    frame = lambda k: SensorFrame(ticks, *_scan(lidar, rng), stamp_s=0.2 * k)  # noqa: E731
    pipe.reset(frame(0), (0.0, 0.0, 0.0), bounds=(-2.0, -2.0, 2.0, 2.0))
    for k in range(1, 8):
        pipe.step(frame(k))
    seen = PILLARS[:3]
    lm = pipe.landmarks
    assert len(lm) == len(seen)
    d = np.linalg.norm(lm[:, None] - seen[None], axis=2)
    assert d.min(axis=0).max() < 0.01  # each pillar in view mapped within 1 cm


def test_geometry_and_angles_are_not_both_accepted() -> None:
    with pytest.raises(ValueError, match="geometry or as angles_rad"):
        SlamPipeline(geometry=SICK_180, angles_rad=SICK_180.angles_rad)

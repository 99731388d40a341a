"""Worlds from map_server maps: walls where the map is occupied, the right way up, pillars and start."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.constants import SCAN_OFFSET_X_M
from navgym.slam.grid import OccupancyGrid
from navgym.slam.map_io import save_map
from navgym.worlds.from_map import occupied_rectangles, world_from_cells, world_from_map

RES = 0.05


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_rectangles_cover_exactly_the_occupied_cells(seed: int) -> None:
    occ = np.random.default_rng(seed).random((17, 23)) < 0.35
    cover = np.zeros_like(occ, dtype=np.int64)
    for r0, c0, r1, c1 in occupied_rectangles(occ):
        cover[r0:r1, c0:c1] += 1
    np.testing.assert_array_equal(cover, occ.astype(np.int64))  # every cell once, no free cell covered


def _asymmetric_cells() -> np.ndarray:
    """A 4 m x 3 m room (walls one cell thick) with an L-shaped block near its (+x, +y) corner only."""
    v = np.zeros((60, 80), dtype=np.int64)
    v[0, :] = v[-1, :] = 100
    v[:, 0] = v[:, -1] = 100
    v[44:50, 60:70] = 100  # y 2.2-2.5, x 3.0-3.5
    v[30:50, 66:70] = 100  # the L's vertical leg, x 3.3-3.5, y 1.5-2.5
    return v


def _check_orientation(world: object, origin: tuple[float, float]) -> None:
    ox, oy = origin
    assert world.contains(np.array([[ox + 3.25, oy + 2.35]]))[0]  # type: ignore[attr-defined]
    assert not world.contains(np.array([[ox + 0.75, oy + 0.65]]))[0]  # the mirrored spot is free
    assert not world.contains(np.array([[ox + 3.25, oy + 0.65]]))[0]  # flipped vertically: free
    # a ray from the room's middle along +x stops at the east wall (x = 3.95)
    d = world.ray_cast((ox + 2.0, oy + 0.8), np.array([0.0]), 10.0)[0]  # type: ignore[attr-defined]
    assert d == pytest.approx(1.95, abs=1e-9)


def test_cells_become_walls_the_right_way_up() -> None:
    world = world_from_cells(_asymmetric_cells(), RES, (-1.0, 2.0))
    _check_orientation(world, (-1.0, 2.0))
    assert world.bounds == (-1.0, 2.0, 3.0, 5.0)
    assert world.is_free(world.default_start[:2], 0.105)


def test_a_map_saved_by_save_map_round_trips_into_a_world(tmp_path: Path) -> None:
    cells = _asymmetric_cells()
    cells[20:25, 5:10] = -1  # a hole nobody mapped
    grid = OccupancyGrid.from_array(cells, RES, (0.5, -0.25))
    yaml_path = tmp_path / "lab.yaml"
    save_map(grid, yaml_path)
    with yaml_path.open("a") as f:
        f.write("pillars: [[1.0, 0.5, 0.1]]\nstart: [2.5, 0.55, 1.0]\n")
    world = world_from_map(f"map:{yaml_path}")
    _check_orientation(world, (0.5, -0.25))
    np.testing.assert_allclose(world.cylinders, [[1.0, 0.5, 0.1]])
    assert world.default_start == (2.5, 0.55, 1.0)
    assert world.contains(np.array([[0.5 + 0.375, -0.25 + 1.125]]))[0]  # unknown is a wall (fail closed)
    opened = world_from_map(yaml_path, unknown="free")
    assert not opened.contains(np.array([[0.5 + 0.375, -0.25 + 1.125]]))[0]


def test_bad_map_worlds_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown must be 'occupied' or 'free'"):
        world_from_cells(_asymmetric_cells(), RES, (0, 0), unknown="maybe")
    with pytest.raises(ValueError, match="within ROBOT_RADIUS_M of a wall"):
        world_from_cells(_asymmetric_cells(), RES, (0, 0), start=(0.02, 0.02, 0.0))
    with pytest.raises(ValueError, match="no free cell"):
        world_from_cells(np.full((5, 5), 100), RES, (0, 0))
    grid = OccupancyGrid.from_array(_asymmetric_cells(), RES, (0, 0))
    save_map(grid, tmp_path / "m.yaml")
    (tmp_path / "m.pillars.yaml").write_text("[[1, 1, -0.2]]\n")
    with pytest.raises(ValueError, match=r"pillars must be a list of \[x, y, radius > 0\]"):
        world_from_map(tmp_path / "m.yaml")


@pytest.mark.parametrize("backend", ["kinematic", "pybullet"])
def test_gym_make_simulates_in_a_users_map(tmp_path: Path, backend: str) -> None:
    import gymnasium as gym

    import navgym  # noqa: F401

    grid = OccupancyGrid.from_array(_asymmetric_cells(), RES, (0.0, 0.0))
    save_map(grid, tmp_path / "lab.yaml")
    from navgym.robot.sensor_models import LidarConfig

    lidar = LidarConfig(noise="none")  # exact ranges (mm quantisation only), to compare with the ray cast
    env = gym.make("EKFNav-v0", backend=backend, world=f"map:{tmp_path / 'lab.yaml'}", sensing="ideal", lidar=lidar)
    try:
        obs, info = env.reset(seed=0)
        world = env.get_wrapper_attr("world")
        assert world.name == f"map:{tmp_path / 'lab.yaml'}"
        _check_orientation(world, (0.0, 0.0))
        # the simulated lidar sees the map's walls: every beam's range is the ray cast into the map's world
        pose = info["pose_true"]
        origin = pose[:2] + SCAN_OFFSET_X_M * np.array([np.cos(pose[2]), np.sin(pose[2])])
        expected = world.ray_cast(origin, pose[2] + np.deg2rad(np.arange(360.0)), 3.5)
        seen = np.isfinite(expected) & (expected > 0.12)
        assert seen.sum() > 100
        np.testing.assert_allclose(obs["scan"][seen], expected[seen], atol=0.01)
        _obs, _r, term, _trunc, info = env.step(np.zeros(2, dtype=np.float32))
        assert not term
    finally:
        env.close()

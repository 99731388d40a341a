"""PyBullet lidar against the analytic geometry of World.ray_cast, and the scene builder."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from navgym.robot.sensor_models import LidarConfig
from navgym.sim.client import connect
from navgym.sim.lidar import SCAN_ORIGIN_M, PyBulletLidar
from navgym.sim.scene import (
    SceneConfig,
    build_scene,
    cylinder_polygon,
    cylinder_radial_error_m,
    prism_mesh,
    remove_scene,
)
from navgym.worlds import turtlebot3_world

POSES = [
    (-2.0, -0.5, 0.0),
    (0.55, 0.55, 0.3),
    (-0.55, 0.3, 2.0),
    (1.6, -0.6, -1.0),
    (0.0, -1.7, 1.2),
    (-1.6, 1.2, -2.5),
]
WORLD = turtlebot3_world()


def _frame(x: float, y: float, th: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(th), np.sin(th)
    return np.array([x, y, 0.0]), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _reference(x: float, y: float, th: float, cfg: LidarConfig, max_range_m: float) -> np.ndarray:
    origin = np.array([x, y]) + SCAN_ORIGIN_M[0] * np.array([np.cos(th), np.sin(th)])
    return WORLD.ray_cast(origin, cfg.angles_rad + th, max_range_m)


@pytest.fixture(scope="module", params=["mesh", "primitive"])
def lidar_none(request: pytest.FixtureRequest) -> PyBulletLidar:
    c = connect(False)
    build_scene(c, WORLD, SceneConfig(representation=request.param))
    yield PyBulletLidar(c, LidarConfig(noise="none"))
    c.disconnect()


def test_exact_ranges_match_ray_cast(lidar_none: PyBulletLidar) -> None:
    cfg = lidar_none.config
    rng = np.random.default_rng(0)
    for pose in POSES:
        ref = _reference(*pose, cfg, cfg.max_range_m)
        scan, valid = lidar_none.scan(*_frame(*pose), rng)
        expect_valid = np.isfinite(ref) & (ref >= cfg.min_range_m)
        if _is_mesh(lidar_none):
            # hit/miss may differ only for beams tangent to a pillar within the polygon's radial error
            differ = valid != expect_valid
            assert np.all(_tangent_gap(pose, cfg)[differ] <= cylinder_radial_error_m(0.15, 192) + 1e-9)
            both = valid & expect_valid
            assert both.sum() >= expect_valid.sum() - 2
            # 0.5 mm quantisation + the 192-gon's radial error, amplified at grazing incidence
            np.testing.assert_allclose(scan[both], ref[both], atol=0.5e-3 + 0.5e-3)
        else:
            # Bullet's convex ray cast stops at the collision margin: short by ~1 mm on faces, more
            # at grazing incidence near corners (see benchmarks/bench_sim.py)
            both = valid & expect_valid
            assert both.sum() >= 0.97 * expect_valid.sum()
            assert np.median(np.abs(scan[both] - ref[both])) < 2e-3
        assert np.all(scan[~valid] == 0.0)


def _tangent_gap(pose: tuple[float, float, float], cfg: LidarConfig) -> np.ndarray:
    """Per beam, min over pillars ahead of | perpendicular distance of the centre from the beam - r |."""
    x, y, th = pose
    o = np.array([x, y]) + SCAN_ORIGIN_M[0] * np.array([np.cos(th), np.sin(th)])
    a = cfg.angles_rad + th
    d = np.stack([np.cos(a), np.sin(a)], 1)
    rel = WORLD.cylinders[:, :2] - o
    along = d @ rel.T
    perp = np.abs(d[:, 0:1] * rel[None, :, 1] - d[:, 1:2] * rel[None, :, 0])
    gap = np.where(along > 0, np.abs(perp - WORLD.cylinders[None, :, 2]), np.inf)
    return gap.min(axis=1)


def _is_mesh(lidar: PyBulletLidar) -> bool:
    import pybullet as pb

    c = lidar.client
    return any(
        c.getCollisionShapeData(b, -1)[0][2] == pb.GEOM_MESH and c.getNumJoints(b) == 0
        for b in range(1, c.getNumBodies())
    )


@pytest.fixture(scope="module")
def lidar_mesh() -> PyBulletLidar:
    c = connect(False)
    build_scene(c, WORLD, SceneConfig())
    yield PyBulletLidar(c, LidarConfig(noise="none"))
    c.disconnect()


def test_beams_beyond_max_range_read_zero(lidar_mesh: PyBulletLidar) -> None:
    """(The "primitive" scene fails this: its convex margins make some far beams graze a corner.)"""
    lidar_none = lidar_mesh
    cfg = lidar_none.config
    rng = np.random.default_rng(0)
    far_total = 0
    for pose in POSES:
        far = _reference(*pose, cfg, 20.0) > cfg.max_range_m + 0.01
        far &= _tangent_gap(pose, cfg) > cylinder_radial_error_m(0.15, 192)  # not a pillar-grazing beam
        far_total += int(far.sum())
        scan, valid = lidar_none.scan(*_frame(*pose), rng)
        assert np.all(scan[far] == 0.0) and not np.any(valid[far])
        assert np.all(np.isinf(lidar_none.true_ranges(*_frame(*pose))[far]))
    assert far_total > 20  # the poses do look past 3.5 m


def test_robot_body_is_not_seen() -> None:
    """With the robot in the scene, beams start inside its lidar housing and still see only obstacles."""
    from navgym.sim.backend import PyBulletBackend

    b = PyBulletBackend(WORLD, lidar=LidarConfig(noise="none"), sensing="ideal")
    try:
        b.reset(seed=0, options={"start": (-2.0, -0.5, 0.0)})
        ref = WORLD.ray_cast(b.scan_origin()[:2], LidarConfig().angles_rad + b.pose[2], 3.5)
        got = b.true_ranges()
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
        assert np.nanmin(np.where(np.isfinite(got), got, np.nan)) > 0.3
    finally:
        b.close()


@pytest.mark.parametrize("noise", ["lds01", "gaussian"])
def test_default_noise_is_consistent_with_its_sigma(noise: str) -> None:
    """Normalised errors (scan - true) / sigma_eff over many beams are N(0, 1): chi-square and mean bounds.
    sigma_eff^2 = sigma(r)^2 + res^2 / 12 (the millimetre quantisation)."""
    c = connect(False)
    try:
        build_scene(c, WORLD, SceneConfig())
        cfg = LidarConfig(noise=noise)  # type: ignore[arg-type]
        lidar = PyBulletLidar(c, cfg)
        rng = np.random.default_rng(1)
        z: list[np.ndarray] = []
        for pose in POSES:
            true = lidar.true_ranges(*_frame(*pose))
            for _ in range(10):
                scan, valid = lidar.scan(*_frame(*pose), rng)
                ok = valid & np.isfinite(true) & (true > 0.2) & (true < cfg.max_range_m - 0.2)
                sigma = np.sqrt(cfg.noise_std(true[ok]) ** 2 + cfg.resolution_m**2 / 12.0)
                z.append((scan[ok] - true[ok]) / sigma)
        zz = np.concatenate(z)
        n = zz.size
        assert n > 5000
        assert abs(zz.mean()) < 4.0 / np.sqrt(n)
        ss = float(np.sum(zz**2))
        assert stats.chi2.ppf(1e-4, n) < ss < stats.chi2.ppf(1 - 1e-4, n)
    finally:
        c.disconnect()


def test_prism_mesh_faces_point_outward() -> None:
    poly = cylinder_polygon(1.0, -2.0, 0.15, 16)
    verts, idx = prism_mesh([poly], [0.5])
    tri = verts[idx.reshape(-1, 3)]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = tri.mean(axis=1) - np.array([1.0, -2.0, 0.25])
    assert np.all(np.sum(normal * outward, axis=1) > 0)


@pytest.mark.parametrize("segments", [16, 96, 192])
def test_cylinder_polygon_straddles_the_circle(segments: int) -> None:
    r = 0.15
    poly = cylinder_polygon(0.0, 0.0, r, segments)
    vertex_r = np.linalg.norm(poly, axis=1)
    apothem = vertex_r[0] * np.cos(np.pi / segments)
    err = cylinder_radial_error_m(r, segments)
    assert vertex_r == pytest.approx(r + err)
    assert apothem == pytest.approx(r - err)


def test_remove_scene_removes_every_body() -> None:
    c = connect(False)
    try:
        for rep in ("mesh", "primitive"):
            scene = build_scene(c, WORLD, SceneConfig(representation=rep))  # type: ignore[arg-type]
            assert c.getNumBodies() == 2
            remove_scene(c, scene)
            assert c.getNumBodies() == 0
    finally:
        c.disconnect()

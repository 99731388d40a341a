"""The Burger URDF: loads in yourdfpy and PyBullet with the fact-sheet frames, joints and numbers."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
import yourdfpy

from navgym.sim.client import connect
from navgym.sim.robot import TurtleBot3, urdf_path

LINKS = {
    "base_footprint",
    "base_link",
    "wheel_left_link",
    "wheel_right_link",
    "caster_back_link",
    "base_scan",
    "imu_link",
}
JOINTS = {"base_joint", "wheel_left_joint", "wheel_right_joint", "caster_back_joint", "imu_joint", "scan_joint"}


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    with urdf_path() as p:
        return yourdfpy.URDF.load(str(p), load_meshes=False)


def _origin(urdf: yourdfpy.URDF, frame: str) -> np.ndarray:
    return np.asarray(urdf.get_transform(frame, "base_footprint"))


def test_frames_and_joints(urdf: yourdfpy.URDF) -> None:
    assert set(urdf.link_map) == LINKS
    assert set(urdf.joint_map) == JOINTS
    for name in ("wheel_left_joint", "wheel_right_joint"):
        assert urdf.joint_map[name].type == "continuous"
    for name in JOINTS - {"wheel_left_joint", "wheel_right_joint"}:
        assert urdf.joint_map[name].type == "fixed"


def test_wheel_axes_point_along_base_plus_y(urdf: yourdfpy.URDF) -> None:
    """A positive rate on either wheel rolls the robot forward: both spin axes are base +y."""
    for name in ("wheel_left_joint", "wheel_right_joint"):
        j = urdf.joint_map[name]
        axis_base = j.origin[:3, :3] @ np.asarray(j.axis)
        np.testing.assert_allclose(axis_base, [0.0, 1.0, 0.0], atol=1e-12)


def test_geometry_numbers(urdf: yourdfpy.URDF) -> None:
    left = _origin(urdf, "wheel_left_link")[:3, 3]
    right = _origin(urdf, "wheel_right_link")[:3, 3]
    assert left[1] - right[1] == pytest.approx(0.160)
    for link in ("wheel_left_link", "wheel_right_link"):
        (col,) = urdf.link_map[link].collisions
        (vis,) = urdf.link_map[link].visuals
        assert col.geometry.sphere.radius == pytest.approx(0.033)  # mid-plane ground contact
        assert vis.geometry.cylinder.radius == pytest.approx(0.033)
        assert vis.geometry.cylinder.length == pytest.approx(0.018)
    assert left[2] == pytest.approx(0.033)  # axle height = radius: base_footprint is on the ground
    assert _origin(urdf, "base_scan")[:3, 3] == pytest.approx([-0.032, 0.0, 0.182])
    assert _origin(urdf, "imu_link")[:3, 3] == pytest.approx([-0.032, 0.0, 0.078])
    (caster,) = urdf.link_map["caster_back_link"].collisions
    c = _origin(urdf, "caster_back_link")[:3, 3]
    assert c[2] - caster.geometry.sphere.radius == pytest.approx(0.0)  # the caster sphere touches the ground
    for link in urdf.link_map.values():  # primitive collision shapes only
        for col in link.collisions:
            assert col.geometry.mesh is None


def test_masses_and_inertias(urdf: yourdfpy.URDF) -> None:
    lm = urdf.link_map
    assert lm["base_link"].inertial.mass == pytest.approx(0.82573504)
    assert lm["wheel_left_link"].inertial.mass == pytest.approx(0.028498940)
    assert lm["base_scan"].inertial.mass == pytest.approx(0.114)
    assert lm["caster_back_link"].inertial.mass == pytest.approx(0.005)
    i_base = lm["base_link"].inertial.inertia
    assert i_base[0, 0] == pytest.approx(2.2124416e-03)
    assert i_base[0, 1] == pytest.approx(-1.2294101e-05)
    assert i_base[2, 2] == pytest.approx(2.0064271e-03)
    assert lm["wheel_right_link"].inertial.inertia[2, 2] == pytest.approx(2.0712558e-05)  # spin axis
    for link in lm.values():  # every inertia is symmetric positive definite
        i = link.inertial.inertia
        np.testing.assert_array_equal(i, i.T)
        assert np.all(np.linalg.eigvalsh(i) > 0)


@pytest.mark.parametrize("merge", [False, True])
def test_loads_in_pybullet(merge: bool) -> None:
    c = connect(False)
    try:
        robot = TurtleBot3(c, merge_fixed_links=merge)
        expected_links = {"wheel_left_link", "wheel_right_link"} if merge else LINKS - {"base_footprint"}
        assert set(robot.link_ids) == expected_links
        assert set(robot.joint_ids) >= {"wheel_left_joint", "wheel_right_joint"}
        for j in robot.wheel_joint_ids:
            assert c.getJointInfo(robot.body_id, j)[2] == pb.JOINT_REVOLUTE
            assert c.getDynamicsInfo(robot.body_id, j)[0] == pytest.approx(0.028498940)
        masses = [c.getDynamicsInfo(robot.body_id, i)[0] for i in range(-1, c.getNumJoints(robot.body_id))]
        assert sum(masses) == pytest.approx(1.0017, abs=1e-4)
        caster = robot.link_ids.get("caster_back_link", -1)
        lateral, rolling, spinning = (c.getDynamicsInfo(robot.body_id, caster)[i] for i in (1, 6, 7))
        assert (lateral, rolling, spinning) == (0.0, 0.0, 0.0)  # the caster does not drag
        pose = robot.pose2d()
        np.testing.assert_allclose(pose, [0.0, 0.0, 0.0], atol=1e-12)
    finally:
        c.disconnect()

"""Build a :class:`~navgym.worlds.World` into PyBullet as static bodies.

Representation (measured in ``benchmarks/bench_sim.py``): by default the whole world is ONE static
concave triangle mesh (Bullet's BVH triangle mesh). Polygons are extruded exactly; each cylinder
becomes an N-gon prism whose vertices sit at ``r * 2 / (1 + cos(pi/N))``, so the true circle lies
midway between the prism's apothem and vertex radius (radial error <= ``cylinder_radial_error_m``,
0.01 mm for r = 0.15 m and N = 192). Against the alternatives:

* ``"primitive"`` (convex hulls for the polygons, ``GEOM_CYLINDER`` for the pillars): a 360-beam
  ``rayTestBatch`` costs ~4x more, and Bullet's GJK ray cast against convex shapes reads ranges
  short by the collision margin (about 1 mm on flat faces, up to ~10 mm at grazing incidence near
  corners) while the triangle mesh matches ``World.ray_cast`` to float precision on polygons.
* boxes in place of pillars are cheap but wrong by up to metres (a square is not a circle).

Collision filter groups: rays are cast with ``SCENE_GROUP`` as their mask, so they see the
obstacles only (not the robot's own body nor the floor); physics contacts are unaffected.

Meshes are handed to PyBullet as a temporary Wavefront OBJ file, not as ``vertices=`` / ``indices=``
lists. Workaround for PyBullet 3.2.7 itself (``benchmarks/bench_soak.py``, issue 16): a shape created
from in-memory vertex lists is never freed, not by ``removeBody``, ``resetSimulation`` nor
``disconnect``: +1.45 MB per ``createCollisionShape`` of the turtlebot3_world mesh (3564 vertices,
7048 triangles), i.e. per env made. The same mesh loaded from a file is freed with its client
(+0.001 MB per connect / build / disconnect cycle, with the file cache off as ``connect`` sets it).
Ray ranges against the file-loaded mesh differ from the vertex-list one by <= 1.4e-6 m (67k beams from
200 random poses in turtlebot3_world, no hit/miss change), far below the lidar's 1 mm quantisation.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from navgym.worlds import World

SCENE_GROUP = 1  # obstacles (walls, blocks, cylinders)
ROBOT_GROUP = 2
GROUND_GROUP = 4
ALL_GROUPS = SCENE_GROUP | ROBOT_GROUP | GROUND_GROUP

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SceneConfig:
    """``representation``: "mesh" (one static triangle mesh, the default) or "primitive" (convex
    hulls + Bullet cylinders). ``cylinder_segments``: prism sides per cylinder in "mesh" mode.
    ``ground_friction``: Coulomb coefficient of the floor (combined by product with the wheels')."""

    representation: Literal["mesh", "primitive"] = "mesh"
    cylinder_segments: int = 192
    ground_friction: float = 1.0

    def __post_init__(self) -> None:
        if self.representation not in ("mesh", "primitive"):
            raise ValueError(f"representation must be 'mesh' or 'primitive', got {self.representation!r}")
        if self.cylinder_segments < 8:
            raise ValueError(f"cylinder_segments must be >= 8, got {self.cylinder_segments}")
        if not (np.isfinite(self.ground_friction) and self.ground_friction >= 0):
            raise ValueError(f"ground_friction must be finite and >= 0, got {self.ground_friction}")


@dataclass(frozen=True, slots=True)
class Scene:
    """Bodies built for one world: ``obstacle_ids`` are checked for collisions, ``ground_id`` is the floor."""

    world: World
    ground_id: int
    obstacle_ids: tuple[int, ...]
    config: SceneConfig


def cylinder_polygon_radius_m(radius_m: float, segments: int) -> float:
    """Vertex radius of the N-gon whose apothem and vertex radius straddle the circle symmetrically."""
    return 2.0 * radius_m / (1.0 + np.cos(np.pi / segments))


def cylinder_radial_error_m(radius_m: float, segments: int) -> float:
    """Largest radial distance between the circle and its ``cylinder_polygon`` approximation."""
    rv = cylinder_polygon_radius_m(radius_m, segments)
    return float(rv - radius_m)


def cylinder_polygon(x: float, y: float, radius_m: float, segments: int) -> FloatArray:
    """(N, 2) counter-clockwise prism footprint approximating the circle (see module docstring)."""
    a = np.arange(segments) * (2.0 * np.pi / segments)
    rv = cylinder_polygon_radius_m(radius_m, segments)
    return np.stack([x + rv * np.cos(a), y + rv * np.sin(a)], axis=1)


def prism_mesh(polygons: list[FloatArray], heights_m: list[float]) -> tuple[FloatArray, NDArray[np.int32]]:
    """Triangle mesh (vertices (V, 3), flat indices (3T,)) of convex CCW polygons extruded from z = 0
    to their height: outward-facing side quads, a bottom and a top fan."""
    verts: list[FloatArray] = []
    tris: list[NDArray[np.int32]] = []
    base = 0
    for poly, h in zip(polygons, heights_m, strict=True):
        k = len(poly)
        v = np.zeros((2 * k, 3))
        v[:k, :2] = poly
        v[k:, :2] = poly
        v[k:, 2] = h
        i = np.arange(k, dtype=np.int32)
        j = (i + 1) % k
        side = np.concatenate([np.stack([i, j, k + j], 1), np.stack([i, k + j, k + i], 1)])
        f = np.arange(1, k - 1, dtype=np.int32)
        bottom = np.stack([np.zeros_like(f), f + 1, f], 1)
        top = np.stack([np.full_like(f, k), k + f, k + f + 1], 1)
        tris.append(np.concatenate([side, bottom, top]) + base)
        verts.append(v)
        base += 2 * k
    return np.concatenate(verts), np.concatenate(tris).astype(np.int32).reshape(-1)


def _world_mesh(world: World, segments: int) -> tuple[FloatArray, NDArray[np.int32]]:
    polys = [np.asarray(p) for p in world.polygons]
    heights = [world.wall_height_m] * len(polys)
    for x, y, r in world.cylinders:
        polys.append(cylinder_polygon(float(x), float(y), float(r), segments))
        heights.append(world.cylinder_height_m)
    return prism_mesh(polys, heights)


def write_obj(path: str, verts: FloatArray, indices: NDArray[np.int32]) -> None:
    """Write a triangle mesh (vertices (V, 3), flat indices (3T,)) as a Wavefront OBJ (1-based faces);
    vertices at 17 significant digits, i.e. exactly the float64 values."""
    v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    tris = np.asarray(indices, dtype=np.int64).reshape(-1, 3) + 1
    with open(path, "w", encoding="ascii") as f:
        f.write(("v %.17g %.17g %.17g\n" * len(v)) % tuple(v.ravel().tolist()))
        f.write(("f %d %d %d\n" * len(tris)) % tuple(tris.ravel().tolist()))


def _mesh_shapes(
    client: BulletClient,
    tmp_dir: str,
    verts: FloatArray,
    indices: NDArray[np.int32],
    *,
    concave: bool,
    visual: bool,
    rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.85, 1.0),
) -> tuple[int, int]:
    """(collision, visual or -1) shape ids of a mesh loaded from an OBJ file written in ``tmp_dir`` (see the
    module docstring for why not from vertex lists). ``concave``: Bullet's BVH triangle mesh, else the
    convex hull. The file must outlive ``createMultiBody``: PyBullet's renderer reads it again there."""
    fd, path = tempfile.mkstemp(suffix=".obj", dir=tmp_dir)
    os.close(fd)
    write_obj(path, verts, indices)
    flags = pb.GEOM_FORCE_CONCAVE_TRIMESH if concave else 0
    shape = client.createCollisionShape(pb.GEOM_MESH, fileName=path, flags=flags)
    vis = client.createVisualShape(pb.GEOM_MESH, fileName=path, rgbaColor=list(rgba)) if visual else -1
    if shape < 0 or (visual and vis < 0):
        raise RuntimeError(f"PyBullet could not load the scene mesh {path} ({len(verts)} vertices)")
    return shape, vis


def _set_group(client: BulletClient, body: int, link: int, group: int) -> None:
    client.setCollisionFilterGroupMask(body, link, group, ALL_GROUPS)


def build_scene(
    client: BulletClient, world: World, config: SceneConfig | None = None, *, visual: bool = False
) -> Scene:
    """Create the floor and the world's obstacles as static bodies in ``client``."""
    cfg = config or SceneConfig()
    ground = client.createMultiBody(0, client.createCollisionShape(pb.GEOM_PLANE))
    client.changeDynamics(ground, -1, lateralFriction=cfg.ground_friction)
    _set_group(client, ground, -1, GROUND_GROUP)
    if not world.polygons and not len(world.cylinders):
        return Scene(world, ground, (), cfg)
    with tempfile.TemporaryDirectory(prefix="navgym-scene-") as tmp:
        if cfg.representation == "mesh":
            ids = (_build_mesh(client, tmp, world, cfg, visual),)
        else:
            ids = (_build_primitive(client, tmp, world, visual),)
    return Scene(world, ground, ids, cfg)


def _build_mesh(client: BulletClient, tmp_dir: str, world: World, cfg: SceneConfig, visual: bool) -> int:
    verts, idx = _world_mesh(world, cfg.cylinder_segments)
    shape, vis = _mesh_shapes(client, tmp_dir, verts, idx, concave=True, visual=visual)
    body = client.createMultiBody(0, shape, vis)
    _set_group(client, body, -1, SCENE_GROUP)
    return body


def _build_primitive(client: BulletClient, tmp_dir: str, world: World, visual: bool) -> int:
    """One static multibody: a link per polygon (convex hull) and per cylinder (Bullet cylinder)."""
    shapes: list[int] = []
    visuals: list[int] = []
    positions: list[list[float]] = []
    for p in world.polygons:
        v, idx = prism_mesh([np.asarray(p)], [world.wall_height_m])
        shape, vis = _mesh_shapes(client, tmp_dir, v, idx, concave=False, visual=visual)
        shapes.append(shape)
        visuals.append(vis)
        positions.append([0.0, 0.0, 0.0])
    h = world.cylinder_height_m
    for x, y, r in world.cylinders:
        shapes.append(client.createCollisionShape(pb.GEOM_CYLINDER, radius=float(r), height=h))
        visuals.append(client.createVisualShape(pb.GEOM_CYLINDER, radius=float(r), length=h) if visual else -1)
        positions.append([float(x), float(y), h / 2.0])
    n = len(shapes) - 1
    body = client.createMultiBody(
        0,
        shapes[0],
        visuals[0],
        basePosition=positions[0],
        linkMasses=[0.0] * n,
        linkCollisionShapeIndices=shapes[1:],
        linkVisualShapeIndices=visuals[1:],
        linkPositions=positions[1:],
        linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkParentIndices=[0] * n,
        linkJointTypes=[pb.JOINT_FIXED] * n,
        linkJointAxis=[[0.0, 0.0, 1.0]] * n,
    )
    for link in range(-1, n):
        _set_group(client, body, link, SCENE_GROUP)
    return body


WALKER_HEIGHT_M = 1.7  # a standing person: above the lidar plane and the robot
WALKER_PARK_Z_M = -10.0  # an unused walker body waits this far under the floor (no ray or contact reaches it)


def build_walkers(
    client: BulletClient, radii_m: list[float], config: SceneConfig | None = None, *, visual: bool = False
) -> tuple[int, ...]:
    """One static body per radius in ``radii_m``, parked under the floor, to be moved to the walkers'
    positions with ``resetBasePositionAndOrientation`` (no body is created while stepping).

    Each is the N-gon prism of ``config.cylinder_segments`` sides around its own origin as a triangle mesh,
    so rays hit it as exactly as the world's pillars (a Bullet ``GEOM_CYLINDER`` reads short by the
    collision margin, see the module docstring); walkers of one radius share one collision shape, loaded
    from an OBJ file like the world mesh (the issue-16 workaround)."""
    cfg = config or SceneConfig()
    shapes: dict[float, tuple[int, int]] = {}
    bodies: list[int] = []
    with tempfile.TemporaryDirectory(prefix="navgym-walkers-") as tmp:
        for r in radii_m:
            if r not in shapes:
                verts, idx = prism_mesh(
                    [cylinder_polygon(0.0, 0.0, float(r), cfg.cylinder_segments)], [WALKER_HEIGHT_M]
                )
                shapes[r] = _mesh_shapes(client, tmp, verts, idx, concave=True, visual=visual, rgba=(0.9, 0.5, 0.2, 1))
            shape, vis = shapes[r]
            body = client.createMultiBody(0, shape, vis, basePosition=[0.0, 0.0, WALKER_PARK_Z_M])
            _set_group(client, body, -1, SCENE_GROUP)
            bodies.append(body)
    return tuple(bodies)


def remove_scene(client: BulletClient, scene: Scene) -> None:
    """Remove every body ``build_scene`` created."""
    for body in (*scene.obstacle_ids, scene.ground_id):
        client.removeBody(body)

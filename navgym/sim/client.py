"""One PyBullet physics server per backend, and the engine settings the simulation runs with.

Every PyBullet call in navgym goes through a :class:`BulletClient`, which passes its own
``physicsClientId``; two backends in one process therefore never share bodies or settings.

Memory (``benchmarks/bench_soak.py``): PyBullet keeps a process-wide cache of every mesh *file* it
loads, keyed by file name and never emptied (measured: +0.29 MB per distinct world mesh, kept after
``disconnect``). navgym loads its world meshes from temporary OBJ files (see ``navgym.sim.scene``), so
:func:`connect` switches that cache off for every client (``enableFileCaching=0``); with it off a
connect / build / disconnect cycle leaves nothing behind. Collision shapes are freed only by
``resetSimulation`` or ``disconnect``, never by ``removeBody``: :func:`reset_client` is how a client
is emptied for reuse.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class PhysicsConfig:
    """Engine settings (measured in ``benchmarks/bench_sim.py``).

    ``physics_hz``: physics rate (240 Hz by default). ``solver_iterations``: Bullet's PGS iterations
    (default 50 in Bullet; 20 keeps the XL430 velocity motors within 0.1 % of their target on flat
    ground, see ``tests/sim/test_pybullet_backend.py``). ``cone_friction``: Bullet's implicit friction
    cone (off = pyramid approximation, cheaper; the wheels never approach their friction limit at
    2.5 m/s^2). ``substep_block``: physics steps Bullet runs per ``stepSimulation`` call when the wheel
    commands are constant (``numSubSteps``; the same 1/physics_hz integration, fewer Python calls).
    """

    physics_hz: float = 240.0
    solver_iterations: int = 20
    cone_friction: bool = False
    substep_block: int = 8
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        if not (math.isfinite(self.physics_hz) and self.physics_hz > 0):
            raise ValueError(f"physics_hz must be finite and > 0, got {self.physics_hz}")
        if self.solver_iterations < 1:
            raise ValueError(f"solver_iterations must be >= 1, got {self.solver_iterations}")
        if self.substep_block < 1:
            raise ValueError(f"substep_block must be >= 1, got {self.substep_block}")
        if not (math.isfinite(self.gravity_mps2) and self.gravity_mps2 >= 0):
            raise ValueError(f"gravity_mps2 must be finite and >= 0, got {self.gravity_mps2}")

    @property
    def dt_s(self) -> float:
        return 1.0 / self.physics_hz


def steps_per_period(period_s: float, physics_hz: float, *, name: str = "duration_s") -> int:
    """Number of physics steps in ``period_s``; ValueError unless it is a positive integer multiple."""
    n = period_s * physics_hz
    k = round(n) if math.isfinite(n) else 0
    if k < 1 or abs(n - k) > 1e-6 * max(1.0, n):
        raise ValueError(f"{name}={period_s} s is not a positive integer multiple of the physics step 1/{physics_hz} s")
    return int(k)


@contextmanager
def quiet_c_stdout() -> Iterator[None]:
    """Silence C-level stdout (PyBullet prints 'argv[0]=' on connect and every merged link while loading a URDF)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (pytest capture, notebooks)
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(devnull)
        os.close(saved)


def has_display() -> bool:
    """Whether a GUI can open here (X11 or Wayland): PyBullet's GUI without one kills the interpreter."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def connect(gui: bool = False) -> BulletClient:
    """A new physics server: DIRECT (headless) or GUI (RuntimeError, not a dead interpreter, without a display)."""
    if gui and not has_display():
        raise RuntimeError("the PyBullet GUI needs a display (DISPLAY is not set); render headless with rgb_array")
    with quiet_c_stdout():
        client = BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT)
    _disable_file_cache(client)
    if gui:
        client.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0)
    logger.debug("connected pybullet client %d (gui=%s)", client._client, gui)
    return client


def _disable_file_cache(client: BulletClient) -> None:
    # PyBullet's mesh-file cache is global and keyed by file name: with it on, every distinct world
    # would stay in memory for the life of the process (see the module docstring).
    client.setPhysicsEngineParameter(enableFileCaching=0)


def reset_client(client: BulletClient) -> None:
    """Remove every body, collision/visual shape and saved state from ``client`` (``resetSimulation``;
    the only call besides ``disconnect`` that frees collision shapes). Engine parameters must be applied
    again afterwards (:meth:`Stepper.apply`)."""
    client.resetSimulation()
    _disable_file_cache(client)


class Stepper:
    """Runs physics steps in blocks: ``advance(n)`` integrates n steps of 1/physics_hz, ``block`` at a
    time through Bullet's ``numSubSteps``, reconfiguring the engine only when the block size changes."""

    def __init__(self, client: BulletClient, config: PhysicsConfig) -> None:
        self.client = client
        self.config = config
        self._block = 0
        self.apply()

    def apply(self) -> None:
        """(Re)apply gravity and the engine parameters (after construction and after :func:`reset_client`)."""
        cfg = self.config
        self.client.setGravity(0.0, 0.0, -cfg.gravity_mps2)
        self.client.setPhysicsEngineParameter(
            numSolverIterations=cfg.solver_iterations,
            enableConeFriction=int(cfg.cone_friction),
            deterministicOverlappingPairs=1,
        )
        self._block = 0
        self._set_block(1)

    def _set_block(self, k: int) -> None:
        if k != self._block:
            self.client.setPhysicsEngineParameter(fixedTimeStep=k * self.config.dt_s, numSubSteps=k)
            self._block = k

    def step_block(self, k: int) -> None:
        """Advance k physics steps with one ``stepSimulation`` call."""
        self._set_block(k)
        self.client.stepSimulation()

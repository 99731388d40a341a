"""An emulated robot in a child process, so the backend's process holds only what the product holds.

In one process the device emulators' threads, records and plant share the heap (and the RSS reading) with
the backend under test; a soak measurement there cannot tell whose memory grew. :class:`EmulatorProcess`
starts ``python -m navgym.real.emulators.child``, hands it a picklable rig factory (for example
``functools.partial(navgym.envs.emulated.emulated_robot, "turtlebot3_world", start=...)``; it is called
as ``factory(clock=clock)`` and must return an unstarted :class:`EmulatedTurtleBot3`) and the clock's rate
and epoch (``time.monotonic`` is system-wide, so both processes read the same emulated time), and reads
back the two pty paths. The backend in this process opens them as it would open /dev/ttyACM0 and
/dev/ttyUSB0. :meth:`EmulatorProcess.stop` closes the child's stdin: the child stops the rig and exits
(it also does so if this process dies, since its stdin then reaches end of file).
"""

from __future__ import annotations

import os
import pickle
import select
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any, BinaryIO

from navgym.real.clock import ScaledClock
from navgym.real.emulators.rig import EmulatedTurtleBot3, emulator_backend_config

__all__ = ["EmulatorProcess"]

_READY = b"EMULATOR-PORTS "


class EmulatorProcess:
    """``start()`` -> :meth:`backend_config` / :attr:`clock` for the backend -> ``stop()`` (or a context
    manager). :attr:`pid` is the child's, for reading its /proc entries."""

    def __init__(
        self,
        factory: Callable[..., EmulatedTurtleBot3],
        *,
        rate: float = 1.0,
        start_timeout_s: float = 60.0,
    ) -> None:
        if not (start_timeout_s > 0 and start_timeout_s < 3600):
            raise ValueError(f"start_timeout_s must be in (0, 3600) s, got {start_timeout_s}")
        try:
            self._payload = pickle.dumps(factory)
        except (pickle.PicklingError, AttributeError, TypeError) as e:
            raise ValueError(
                f"factory {factory!r} must be picklable (a module-level function or a functools.partial of one): {e}"
            ) from e
        self.clock = ScaledClock(rate)
        self.start_timeout_s = float(start_timeout_s)
        self._proc: subprocess.Popen[bytes] | None = None
        self.opencr_port = ""
        self.lidar_port = ""

    @property
    def pid(self) -> int:
        if self._proc is None:
            raise RuntimeError("EmulatorProcess is not started")
        return self._proc.pid

    def start(self) -> EmulatorProcess:
        """Spawn the child and wait until its emulators run; RuntimeError (with the exit code) if it dies
        first or does not answer within ``start_timeout_s``."""
        if self._proc is not None:
            raise RuntimeError("EmulatorProcess is already started")
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
        proc = subprocess.Popen(
            [sys.executable, "-m", "navgym.real.emulators.child"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            close_fds=True,
        )
        self._proc = proc
        try:
            if proc.stdin is None or proc.stdout is None:  # Popen with PIPE gives both
                raise RuntimeError("emulator child process started without pipes")
            header = pickle.dumps((self.clock.rate, self.clock.epoch_s))
            proc.stdin.write(len(header).to_bytes(4, "little") + header)
            proc.stdin.write(len(self._payload).to_bytes(4, "little") + self._payload)
            proc.stdin.flush()
            line = _read_line(proc.stdout, time.monotonic() + self.start_timeout_s)
            if not line.startswith(_READY):
                code = proc.poll()
                raise RuntimeError(
                    f"emulator child process (pid {proc.pid}) did not start its emulators within "
                    f"{self.start_timeout_s:.0f} s (exit code {code}, last output {line[-200:]!r})"
                )
            self.opencr_port, self.lidar_port = line[len(_READY) :].decode("ascii").split()
        except BaseException:
            self.stop()
            raise
        return self

    def backend_config(self, **overrides: Any) -> Any:
        """TurtleBot3BackendConfig on the child's ptys (as :meth:`EmulatedTurtleBot3.backend_config`)."""
        if not self.opencr_port:
            raise RuntimeError("EmulatorProcess is not started")
        return emulator_backend_config(self.opencr_port, self.lidar_port, **overrides)

    def stop(self, timeout_s: float = 10.0) -> None:
        """Tell the child to stop (its stdin closes), wait for it, kill it if it does not exit. Idempotent."""
        proc, self._proc = self._proc, None
        self.opencr_port = self.lidar_port = ""
        if proc is None:
            return
        for pipe in (proc.stdin, proc.stdout):
            if pipe is not None:
                try:
                    pipe.close()
                except OSError:
                    pass
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def __enter__(self) -> EmulatorProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _read_line(pipe: BinaryIO, deadline: float) -> bytes:
    """One line from the child's stdout (b"" on timeout or end of file)."""
    buf = b""
    fd = pipe.fileno()
    while not buf.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            return buf
        chunk = os.read(fd, 1024)
        if not chunk:
            return buf
        buf += chunk
    return buf.rstrip(b"\n")


def _read_msg(pipe: BinaryIO) -> Any:
    n = int.from_bytes(pipe.read(4), "little")
    return pickle.loads(pipe.read(n))  # our own parent wrote it


def _child_main() -> None:
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    rate, epoch = _read_msg(stdin)
    factory = _read_msg(stdin)
    rig = factory(clock=ScaledClock(rate, epoch_s=epoch)).start()
    try:
        stdout.write(_READY + f"{rig.opencr.port} {rig.lds.port}\n".encode("ascii"))
        stdout.flush()
        while stdin.read(4096):  # until the parent closes our stdin (stop() or its own exit)
            pass
    finally:
        rig.stop()


if __name__ == "__main__":
    _child_main()

"""A pseudo-terminal pair standing in for a USB serial device: the emulator owns the master end, the
driver opens :attr:`PtyLink.port` (the slave's device path) exactly as it would open /dev/ttyACM0.
:class:`PtyDevice` is the start / stop / unplug lifecycle the emulators share."""

from __future__ import annotations

import os
import select
import threading
import tty
from typing import TypeVar


class PtyLink:
    def __init__(self) -> None:
        self.master_fd, self._slave_fd = os.openpty()
        tty.setraw(self._slave_fd)  # no echo, no CR/LF translation: a byte pipe like a USB CDC port
        self.port = os.ttyname(self._slave_fd)
        self.closed = False

    def read(self, timeout_s: float) -> bytes:
        """Bytes the host wrote (b"" on timeout). Raises OSError once closed."""
        if self.closed:
            raise OSError("pty closed")
        r, _, _ = select.select([self.master_fd], [], [], timeout_s)
        if not r:
            return b""
        return os.read(self.master_fd, 4096)

    def write(self, data: bytes) -> None:
        if self.closed:
            raise OSError("pty closed")
        view = memoryview(data)
        while view:
            n = os.write(self.master_fd, view)
            view = view[n:]

    def close(self) -> None:
        """Unplug: the host's next read or write on :attr:`port` fails with EIO."""
        if self.closed:
            return
        self.closed = True
        for fd in (self.master_fd, self._slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass


_D = TypeVar("_D", bound="PtyDevice")


class PtyDevice:
    """The lifecycle shared by the device emulators: a :class:`PtyLink` (the driver opens :attr:`port`) and
    a daemon thread running :meth:`_run` from :meth:`start` until :meth:`stop` (or as a context manager).
    ``_run`` should return soon after ``self._stop`` is set."""

    thread_name = "pty-device"

    def __init__(self) -> None:
        self._link = PtyLink()
        self.port = self._link.port
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self: _D) -> _D:
        """Start the device thread. RuntimeError if it is already running (two threads on one pty would
        split the host's bytes between them) or the pty is closed (stopped or unplugged: build a new one)."""
        if self._thread is not None:
            raise RuntimeError(f"{type(self).__name__} on {self.port} is already started")
        if self._link.closed:
            raise RuntimeError(f"{type(self).__name__} on {self.port} is stopped or unplugged; create a new one")
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._link.close()

    def unplug(self) -> None:
        """Close the pty as a pulled USB cable would."""
        self._link.close()

    def __enter__(self: _D) -> _D:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        raise NotImplementedError

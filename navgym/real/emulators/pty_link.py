"""A pseudo-terminal pair standing in for a USB serial device: the emulator owns the master end, the
driver opens :attr:`PtyLink.port` (the slave's device path) exactly as it would open /dev/ttyACM0."""

from __future__ import annotations

import os
import select
import tty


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

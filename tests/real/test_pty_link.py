"""PtyDevice lifecycle: one device thread per pty, no restart once the pty is closed."""

from __future__ import annotations

import os
import select
import threading

import pytest

from navgym.real.emulators.pty_link import PtyDevice


class _Echo(PtyDevice):
    """Echoes every byte the host writes (the smallest device)."""

    thread_name = "pty-echo-test"

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._link.read(0.01)
            except OSError:
                return
            if data:
                self._link.write(data)


def _running() -> int:
    return sum(t.name == _Echo.thread_name for t in threading.enumerate())


def test_second_start_raises_and_keeps_one_thread() -> None:
    before = _running()
    dev = _Echo().start()
    try:
        with pytest.raises(RuntimeError, match=r"_Echo on /dev/pts/\d+ is already started"):
            dev.start()
        with pytest.raises(RuntimeError, match="already started"):
            dev.__enter__()
        assert _running() == before + 1
        fd = os.open(dev.port, os.O_RDWR | os.O_NOCTTY)  # the one thread still serves the pty
        try:
            os.write(fd, b"ping")
            got = b""
            while len(got) < 4 and select.select([fd], [], [], 5.0)[0]:  # a guard against a hang, not a timing check
                got += os.read(fd, 4)
            assert got == b"ping"
        finally:
            os.close(fd)
    finally:
        dev.stop()
    assert _running() == before


@pytest.mark.parametrize("end", ["stop", "unplug"])
def test_start_after_the_pty_closed_raises(end: str) -> None:
    dev = _Echo()
    getattr(dev, end)()
    with pytest.raises(RuntimeError, match="stopped or unplugged"):
        dev.start()
    dev.stop()  # stop stays idempotent

"""The server's processes end together: the server stops cleanly on SIGINT, SIGTERM or SIGHUP
(ending its dynamic job's worker), and a worker ends by itself when the server dies without
stopping (SIGKILL, a crash), so nothing it started, multiprocessing's resource tracker included,
outlives it. The tracker exits when the last process holding its pipe does: the server and its
workers."""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
from collections.abc import Callable

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: exit status of a worker whose server died (128 + SIGHUP, as a shell reports a hang-up)
ORPHAN_EXIT_CODE = 129


def wait_for_stop_signal(ready: Callable[[], None] = lambda: None) -> int:
    """Block the main thread until one of STOP_SIGNALS arrives; returns its number. `ready` runs once
    the handlers are in place, so whoever learns from it that the server is up can stop it cleanly.
    The previous handlers are restored, so a second Ctrl-C during shutdown interrupts as usual."""
    received: list[int] = []
    stopping = threading.Event()

    def handler(number, _frame):
        received.append(number)
        stopping.set()

    previous = {number: signal.signal(number, handler) for number in STOP_SIGNALS}
    try:
        ready()
        while not stopping.wait(0.5):
            pass
    finally:
        for number, old in previous.items():
            signal.signal(number, old)
    return received[0]


def serve_until_stopped(workbench, server, ready: Callable[[], None] = lambda: None) -> None:
    """Announce with `ready` and run until a stop signal, then end the dynamic job, the re-plan worker
    and the server."""
    try:
        wait_for_stop_signal(ready)
    finally:
        workbench.close()
        server.stop()


def exit_with_parent() -> None:
    """In a multiprocessing child: exit at once when the parent process dies (a daemon thread waits
    on the parent's sentinel, which becomes ready when the parent's end of it closes)."""
    parent = multiprocessing.parent_process()
    if parent is None or parent.sentinel is None:
        return

    def watch() -> None:
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(ORPHAN_EXIT_CODE)

    threading.Thread(target=watch, name="mcplan-parent-watch", daemon=True).start()

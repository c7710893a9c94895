"""TEST HELPER run as a script by tests/test_lifetime.py: the workbench server with a slow dynamic job
(tests/dynamic_standin.py:slow_plan) running, its pid and its child processes' pids printed as one
JSON line, then `serve_until_stopped` as `mcplan serve` runs it."""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from workbench.app import build_app  # noqa: E402
from workbench.files import Workspace  # noqa: E402
from workbench.lifetime import serve_until_stopped  # noqa: E402
from workbench.security import new_token, start_server  # noqa: E402
from workbench.session import Session, packaged_sequences  # noqa: E402


def children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        try:
            status = (entry / "status").read_text()
        except (OSError, ValueError):
            continue
        if f"\nPPid:\t{pid}\n" in status:
            found.append(int(entry.name))
    return found


def main() -> None:
    session = Session.open(str(packaged_sequences()["g1_knee_knocker"]))
    running = start_server("127.0.0.1", 0, new_token())
    wb = build_app(running.server, session, dynamic_target="dynamic_standin:slow_plan",
                   workspace=Workspace.at(tempfile.gettempdir()))
    session.wait_for(0, 300.0)
    wb.dynamics.on_run()
    deadline = time.monotonic() + 300.0      # a loaded machine: the worker imports and loads for a while
    while wb.dynamics.job.state.status != "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    info = {"server": os.getpid(), "worker": wb.dynamics.job._process.pid, "children": children(os.getpid()),
            "status": wb.dynamics.job.state.status}
    # printed once the stop handlers are in place: the test signals as soon as it reads this line
    serve_until_stopped(wb, running.server, ready=lambda: print(json.dumps(info), flush=True))


if __name__ == "__main__":
    main()

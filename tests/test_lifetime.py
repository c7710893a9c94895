"""Nothing the workbench server starts outlives it: after SIGTERM, SIGINT or even SIGKILL of the
server, its dynamic job's worker and multiprocessing's resource tracker are gone within seconds."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("viser")

ROOT = Path(__file__).resolve().parents[1]
HELPER = Path(__file__).with_name("lifetime_server.py")
GONE_WITHIN_S = 10.0     # s, generous: the machine running the tests may be loaded


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"          # a zombie has ended; only its exit status waits for its parent


def start_server() -> tuple[subprocess.Popen, dict]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    process = subprocess.Popen([sys.executable, str(HELPER)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True)
    for line in process.stdout:
        if line.startswith("{"):
            return process, json.loads(line)
    process.kill()
    raise AssertionError(f"the helper server exited with {process.wait()} before it printed its processes")


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=lambda s: s.name)
def test_children_end_with_the_server(stop):
    process, info = start_server()
    try:
        assert info["status"] == "running", "the dynamic job was not running"
        spawned = set(info["children"])
        assert info["worker"] in spawned and len(spawned) >= 2, f"expected the worker and the resource tracker: {info}"
        assert all(alive(pid) for pid in spawned)
        started = time.monotonic()
        process.send_signal(stop)
        code = process.wait(timeout=60)
        while any(alive(pid) for pid in spawned) and time.monotonic() - started < GONE_WITHIN_S:
            time.sleep(0.05)
        left = [pid for pid in spawned if alive(pid)]
        assert not left, f"still running {GONE_WITHIN_S} s after {stop.name}: {left}"
        assert code == (-signal.SIGKILL if stop == signal.SIGKILL else 0)
    finally:
        if process.poll() is None:
            process.kill()


@pytest.mark.slow
def test_mcplan_serve_prints_a_url_that_opens(tmp_path):
    """The README's flow: `mcplan serve` prints one URL; it opens (the token is in it), the bare
    address does not, and SIGTERM ends the server with status 0."""
    import http.client
    import re
    from urllib.parse import urlsplit

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    process = subprocess.Popen([sys.executable, "-m", "workbench.cli", "serve", "--port", "0", "--workdir", str(tmp_path)],
                               cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        lines = []
        for line in process.stdout:
            lines.append(line)
            if "mcplan workbench on" in line:
                break
        urls = re.findall(r"http://\S+", "".join(lines))
        assert len(urls) == 1, lines                      # viser's own token-less banner is not printed
        url = urlsplit(urls[0])
        assert url.query.startswith("token=") and str(tmp_path) in lines[-1]

        def status(path: str) -> int:
            connection = http.client.HTTPConnection(url.hostname, url.port, timeout=10)
            connection.request("GET", path)
            code = connection.getresponse().status
            connection.close()
            return code

        assert status(f"/?{url.query}") == 200 and status("/") == 403
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=30) == 0
    finally:
        if process.poll() is None:
            process.kill()

"""Real-browser test: Debian chromium driven by Playwright opens the workbench, waits for the robot to
render, edits a target in the GUI, waits for the new plan's status, starts and cancels a dynamic job
(test double tests/dynamic_standin.py:slow_plan in a real worker process), and saves a screenshot.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--no-first-run"]
#: Where the screenshot goes: pytest's temporary folder, or $MCPLAN_SCREENSHOT (the README's
#: docs/workbench.png is refreshed with MCPLAN_SCREENSHOT=docs/workbench.png pytest -m browser).
SCREENSHOT_ENV = "MCPLAN_SCREENSHOT"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def served():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} is not installed (apt-get install chromium)")
    playwright = pytest.importorskip("playwright.sync_api")
    import viser

    from workbench.app import build_app
    from workbench.session import Session, packaged_sequences

    session = Session.open(str(packaged_sequences()["g1_knee_knocker"]))
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port)
    wb = build_app(server, session, dynamic_target="dynamic_standin:slow_plan")
    session.wait_for(0, 30.0)
    try:
        yield wb, port, playwright
    finally:
        wb.close()
        server.stop()


def wait_until(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_browser_session(served, tmp_path):
    wb, port, playwright = served
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 700})
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("canvas", timeout=30_000)
            page.get_by_text("plan ok").first.wait_for(timeout=30_000)
            wait_until(lambda: len(wb.server.get_clients()) >= 1, 10.0, "the browser to connect")
            page.wait_for_timeout(3000)   # software WebGL: let the robot meshes arrive and render

            # edit the torso's first target: the x field of "Target (m)" in the expanded "Frame T" folder
            generation = wb.session.generation
            target = page.get_by_text("Target (m)").first.locator("xpath=ancestor::*[.//input][1]").locator("input").first
            target.fill("0.14")
            target.press("Enter")
            wait_until(lambda: wb.session.generation > generation, 10.0, "the edit to reach the server")
            result = wb.session.wait_for(wb.session.generation, 30.0)
            assert result.ok, result.message
            assert np.isclose(wb.session.sequence.segments[0].motion["T"][0], 0.14)
            page.get_by_text(result.message.split(";")[0]).first.wait_for(timeout=15_000)
            page.wait_for_timeout(1500)
            screenshot = Path(os.environ.get(SCREENSHOT_ENV, tmp_path / "workbench.png"))
            page.screenshot(path=str(screenshot))
            assert screenshot.stat().st_size > 10_000  # a rendered page, not a blank one

            # start and cancel a dynamic job
            page.get_by_role("tab", name="Dynamics").click()
            page.get_by_role("button", name="Run dynamics").click()
            page.get_by_text("dynamic job: iteration").first.wait_for(timeout=60_000)
            assert wb.job is not None and wb.job.running
            page.get_by_role("button", name="Cancel", exact=True).click()
            wait_until(lambda: wb.job.state.status == "cancelled", 5.0, f"cancel ({wb.job_status.content})")
            # from the click reaching the server to the job's end: within 1 s
            assert wb.job.state.ended_at - wb.cancel_requested_at <= 1.0
            page.get_by_text("dynamic job cancelled").first.wait_for(timeout=10_000)
        finally:
            browser.close()

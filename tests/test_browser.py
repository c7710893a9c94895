"""Real-browser test: Debian chromium driven by Playwright opens the workbench at the URL with its
token (as `mcplan serve` prints it), waits for the robot to render, edits a target in the GUI, waits
for the new plan's status, starts and cancels a dynamic job (test double
tests/dynamic_standin.py:slow_plan in a real worker process), and saves a screenshot. A page of
another origin in the same browser cannot open the workbench's websocket, token or not.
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

    from workbench.app import build_app
    from workbench.security import new_token, start_server
    from workbench.session import Session, packaged_sequences

    session = Session.open(str(packaged_sequences()["g1_knee_knocker"]))
    running = start_server("127.0.0.1", free_port(), new_token())
    wb = build_app(running.server, session, dynamic_target="dynamic_standin:slow_plan")
    session.wait_for(0, 30.0)
    try:
        yield wb, running, playwright
    finally:
        wb.close()
        running.server.stop()


def dismiss_software_webgl_note(page) -> None:
    """Close viser's "Software WebGL rendering detected" notification (this test renders with
    swiftshader; a user's GPU shows none), as its close button would."""
    note = page.locator(".mantine-Notification-root", has_text="Software WebGL")
    if note.count():
        note.first.locator("button").first.dispatch_event("click")
        note.first.wait_for(state="detached", timeout=10_000)


def wait_until(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_browser_session(served, tmp_path):
    wb, running, playwright = served
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 700})
            page.goto(running.url)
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
            dismiss_software_webgl_note(page)
            screenshot = Path(os.environ.get(SCREENSHOT_ENV, tmp_path / "workbench.png"))
            page.screenshot(path=str(screenshot))
            assert screenshot.stat().st_size > 10_000  # a rendered page, not a blank one

            # start and cancel a dynamic job
            page.get_by_role("tab", name="Dynamics").click()
            page.get_by_role("button", name="Run dynamics").click()
            page.get_by_text("dynamic job: iteration").first.wait_for(timeout=60_000)
            assert wb.dynamics.job is not None and wb.dynamics.job.running
            page.get_by_role("button", name="Cancel", exact=True).click()
            wait_until(lambda: wb.dynamics.job.state.status == "cancelled", 5.0, f"cancel ({wb.dynamics.job_status.content})")
            # from the click reaching the server to the job's end: within 1 s
            assert wb.dynamics.job.state.ended_at - wb.dynamics.cancel_requested_at <= 1.0
            page.get_by_text("dynamic job cancelled").first.wait_for(timeout=10_000)
        finally:
            browser.close()


#: What a Python repr leaks into the page: dict braces, quoted keys, mapping proxies, long floats.
PYTHON_REPR = r"[{}]|'\w+':|MappingProxyType|\d\.\d{5,}"


def wait_for_gui(page, wb, timeout_ms: float) -> None:
    """The page shows the control panel and the server holds a plan (not the status line's text:
    that depends on what an earlier test of the module did last)."""
    page.get_by_role("tab", name="Dynamics").wait_for(timeout=timeout_ms)
    assert wb.session.result.ok, wb.status_text


def open_workbench(browser, running, wb):
    page = browser.new_page(viewport={"width": 1100, "height": 700}, accept_downloads=True)
    page.goto(running.url)
    page.wait_for_selector("canvas", timeout=30_000)
    wait_for_gui(page, wb, 30_000)
    wait_until(lambda: len(wb.server.get_clients()) >= 1, 10.0, "the browser to connect")
    page.wait_for_timeout(3000)   # software WebGL: let the robot meshes arrive and render
    return page


def pick_tab(page, name: str) -> None:
    """Select a tab with the events a pointer sends, dispatched in the page: under software WebGL on a
    loaded machine, Playwright's real clicks wait for a frame that can take longer than their timeout."""
    tab = page.get_by_role("tab", name=name)
    for kind in ("pointerdown", "mousedown", "pointerup", "mouseup", "click"):
        tab.dispatch_event(kind)
    page.wait_for_function("(name) => document.querySelector(`[role=tab][title='${name}']`).ariaSelected === 'true'", arg=name)


def run_dynamics(page) -> None:
    """Press Run dynamics in the Dynamics tab and wait until the job is done."""
    pick_tab(page, "Dynamics")
    page.get_by_role("button", name="Run dynamics").dispatch_event("click")
    page.get_by_text("dynamic job done").first.wait_for(timeout=180_000)


def panel_text(page, button: str) -> str:
    """The visible text of the tab panel that holds `button` (the nearest ancestor holding the tab's
    plots too)."""
    return page.evaluate("""(label) => {
      let e = [...document.querySelectorAll('button')].find(b => b.innerText.trim() === label);
      while (e.parentElement && !e.parentElement.querySelector('[role=tab]')) e = e.parentElement;
      return e.innerText;
    }""", button)


def test_dynamics_summary_is_short_and_an_edit_keeps_stale_results_out_of_the_export(served, tmp_path):
    """After a dynamic run the Dynamics tab reads as a short summary (the full report collapsed);
    after an edit the summary says stale and the downloaded plan JSON has no dynamic part."""
    import json
    import re

    wb, running, playwright = served
    wb.dynamics.target = "dynamic_standin:quick_plan"
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = open_workbench(browser, running, wb)
            run_dynamics(page)
            page.wait_for_timeout(500)
            text = panel_text(page, "Run dynamics")
            assert "tracking RMS" in text and "iterations" in text, text
            assert len(text) <= 800, f"{len(text)} characters:\n{text}"
            assert not re.search(PYTHON_REPR, text), text

            pick_tab(page, "Sequence")
            generation = wb.session.generation
            target = page.get_by_text("Target (m)").first.locator("xpath=ancestor::*[.//input][1]").locator("input").first
            target.fill(f"{float(target.input_value()) + 0.02:.3f}")
            target.press("Enter")
            wait_until(lambda: wb.session.generation > generation, 10.0, "the edit to reach the server")
            wb.session.wait_for(wb.session.generation, 30.0)
            page.get_by_text("stale").first.wait_for(timeout=10_000)
            pick_tab(page, "Files")
            page.get_by_text("kinematic plan only").first.wait_for(timeout=10_000)
            page.get_by_role("button", name="Download plan JSON").dispatch_event("click")
            link = page.locator("a[download$='.plan.json']").last   # viser's notification holds the file's link
            link.wait_for(timeout=60_000)
            with page.expect_download(timeout=60_000) as download:
                link.dispatch_event("click")
            path = tmp_path / "plan.json"
            download.value.save_as(path)
            document = json.loads(path.read_text())
            assert "dynamic" not in document and "kinematic" in document
            assert document["sequence"] == json.loads(json.dumps(plan_sequence_table(wb)))
        finally:
            browser.close()
            wb.dynamics.target = "dynamic_standin:slow_plan"


def folder_open(page, label: str) -> bool | None:
    """Whether the folder headed `label` shows its inputs (its collapse region is not aria-hidden);
    None when no such folder is on the page."""
    return page.evaluate("""(label) => {
      const head = [...document.querySelectorAll('div')].find(d => d.firstChild && d.firstChild.nodeType === 3
                                                             && d.firstChild.textContent.trim() === label);
      return head ? head.nextElementSibling.getAttribute('aria-hidden') === 'false' : null;
    }""", label)


def test_tabs_fit_one_row_and_picking_a_segment_opens_its_moving_frames(served):
    """In a 1400 x 900 window every tab of the control panel sits on one row; picking segment 4 in
    the Segment menu opens the folders of T, RF and RK (the frames it moves) and closes the others."""
    from planner_core.frames import FRAMES

    wb, running, playwright = served
    wb.editor.segment_dropdown.value = "1"
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(running.url)
            wait_for_gui(page, wb, 60_000)
            rows = page.evaluate("() => new Set([...document.querySelectorAll('[role=tab]')].map(t => Math.round(t.getBoundingClientRect().top))).size")
            assert page.get_by_role("tab").count() == 6 and rows == 1, f"{rows} rows of tabs"
            assert {f: folder_open(page, f"Frame {f}") for f in FRAMES} == {f: f in ("T", "LH") for f in FRAMES}
            # Playwright's own clicks wait for frames that software WebGL draws slowly: dispatch them
            page.get_by_label("Segment").dispatch_event("click")
            page.get_by_role("option", name="4", exact=True).dispatch_event("click")
            wait_until(lambda: wb.editor.segment == 3, 10.0, "the pick to reach the server")
            wanted = {f: f in ("T", "RF", "RK") for f in FRAMES}
            wait_until(lambda: {f: folder_open(page, f"Frame {f}") for f in FRAMES} == wanted, 10.0,
                       "the folders of segment 4's frames to open")
        finally:
            browser.close()
            wb.editor.segment_dropdown.value = "1"


def test_simulate_shows_its_verdict_and_the_ghost(served):
    """Run dynamics, then Simulate (stand-ins in real worker processes) from the page: the verdict
    reaches the page's status, by then the simulated robot's translucent meshes are drawn (server side:
    the page's three.js scene is not read here)."""
    wb, running, playwright = served
    wb.dynamics.target, wb.simulation.target = "dynamic_standin:quick_plan", "dynamic_standin:quick_simulation"
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = open_workbench(browser, running, wb)
            run_dynamics(page)
            simulate = page.get_by_role("button", name="Simulate", exact=True)
            wait_until(lambda: simulate.is_enabled(), 10.0, "Simulate to be offered")
            simulate.dispatch_event("click")
            page.get_by_text("simulation: fell at t =").first.wait_for(timeout=180_000)
            ghost = wb.view.ghost_view
            assert ghost is not None and all(h.opacity == 0.35 for h in ghost.handles if h)
        finally:
            browser.close()
            wb.dynamics.target = "dynamic_standin:slow_plan"


def plan_sequence_table(wb) -> dict:
    from planner_core.plan_io import plan_to_dict

    return plan_to_dict(wb.session.result.plan)["sequence"]


#: A page of another origin that tries the workbench's websocket, with and without its token.
FOREIGN_PAGE = """<!doctype html><script>
window.outcomes = [];
for (const url of %s) {
  const ws = new WebSocket(url, ["viser-v%s"]);
  ws.onopen = () => window.outcomes.push("open " + url);
  ws.onclose = () => window.outcomes.push("closed " + url);
}
</script>"""


def serve_page(body: bytes):
    """A second local web server (another port of 127.0.0.1) serving one page."""
    import http.server
    import threading

    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Page)
    threading.Thread(target=server.serve_forever, name="foreign-page", daemon=True).start()
    return server


def test_pages_of_other_origins_cannot_connect(served):
    """The foreign page comes from another local web server (another port of 127.0.0.1): chromium
    itself blocks public pages from local addresses (Local Network Access), but not this one, and it
    even sends the token cookie along (cookies do not separate ports), so only the server's Origin
    check refuses it."""
    wb, running, playwright = served
    import viser

    port = running.server.get_port()
    urls = [f"ws://127.0.0.1:{port}/", f"ws://127.0.0.1:{port}/?token={running.gatekeeper.token}"]
    foreign = serve_page((FOREIGN_PAGE % (urls, viser.__version__)).encode())
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_context().new_page()
            response = page.goto(f"http://127.0.0.1:{port}/")              # without the token: refused
            assert response.status == 403 and "token" in page.content()
            assert page.goto(running.url).status == 200                   # sets the token cookie
            clients = len(wb.server.get_clients())
            page.goto(f"http://127.0.0.1:{foreign.server_address[1]}/")
            wait_until(lambda: len(page.evaluate("window.outcomes")) == len(urls), 15.0, "both sockets to close")
            outcomes = page.evaluate("window.outcomes")
            assert sorted(outcomes) == sorted(f"closed {url}" for url in urls), outcomes
            assert len(wb.server.get_clients()) <= clients
        finally:
            browser.close()
            foreign.shutdown()

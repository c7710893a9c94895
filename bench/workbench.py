"""Workbench latency bench (prints JSON), on the G1 knee-knocker.

    python bench/workbench.py [--edits 8] [--skip-first-plan] [--skip-dynamic] [--json out.json]
                              [--chromium-args "--no-sandbox ..."]

first_plan: `mcplan serve` in a subprocess (it prints its URL once the first plan is computed and
drawn); from that line to the GUI's tabs, then to the first plan's status ("plan ok"), shown in a
chromium (Playwright) opened beforehand. url_to_plan_shown_s is Playwright's visibility wait, begun
once the tabs showed: each wait polls on the page's main thread, so it also waits out any long task
after the text appeared. url_to_plan_in_dom_s and url_to_plan_painted_s are stamped in the page
(MARK_TEXT): "plan ok" in the DOM, then the first task after the next animation frame (the page has
painted since). Bar (issue 22): plan painted <= 1.5 s. url_to_scene_drawn_s is the 3-D scene's time, to the first frame issuing >= 60 WebGL draw calls (the
robot's 35 meshes and the environment's 23 among them; viser's empty scene issues < 15), counted
once the page's next animation frame runs (that frame's GPU work done). bare_viser_url_to_text_shown_s:
the same for a viser server with one text line and no scene, in the same browser: the floor (loading
viser's client and opening its websocket).
edit_to_draw_ms: from a target edit (the LH target of segment 1 moved by ±2 cm through its GUI
handle, as a browser edit arrives) to the new trajectory sent to the browser (SceneView draw done).
Bar: median <= 150 ms.
callback_during_job_ms: time-slider callbacks (pose the robot, move markers) while the dynamic job
runs in its worker process. Bar: none over 50 ms.
dynamic: the same G1 solve three ways: (a) from a script (plan_dynamic in this process, the robot's
default options, wall time around the call, as bench/dynamic.py), (b) a workbench job on the worker
spawned ahead (Run pressed once it has preloaded), (c) a job as before this bench's fix: a worker
spawned at Run, with solver.threads = 1. For the jobs the phases are split: start to the request
received (process start and imports), to the solve starting (loading robot, scene, plan), to done.
Bar: (b) / (a) <= 1.3.
The machine is shared: `uptime`'s load is printed beside the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# this file is named like the package: drop bench/ from the path so `workbench` is the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
#: Draw calls in one frame that mean the workbench's scene (robot and environment) was drawn.
SCENE_DRAWS = 60
#: Page script: counts drawElements calls per animation frame; marks the first frame with
#: SCENE_DRAWS or more, then the frame after it (window.__mcplanSceneDrawn, performance.now() ms).
COUNT_DRAWS = """(() => {
  let draws = 0, last = 0;
  for (const proto of [WebGL2RenderingContext.prototype, WebGLRenderingContext.prototype]) {
    const draw = proto.drawElements;
    proto.drawElements = function (...args) { draws++; return draw.apply(this, args); };
  }
  const frame = () => {
    if (draws - last >= %d) { requestAnimationFrame(() => { window.__mcplanSceneDrawn = performance.now(); }); return; }
    last = draws;
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
})();""" % SCENE_DRAWS
#: Page script: when "plan ok" enters the DOM (window.__mcplanTextInDom) and the first task after the
#: next animation frame (window.__mcplanTextPainted: a rendering update, paint included, has run
#: since), performance.now() ms.
MARK_TEXT = """(() => {
  const watch = new MutationObserver(() => {
    if (window.__mcplanTextInDom === undefined && (document.body.innerText || "").includes("plan ok")) {
      window.__mcplanTextInDom = performance.now();
      requestAnimationFrame(() => setTimeout(() => { window.__mcplanTextPainted = performance.now(); }, 0));
    }
  });
  document.addEventListener("DOMContentLoaded", () => watch.observe(document.body, {childList: true, subtree: true, characterData: true}));
})();"""
SEQUENCE = "g1_knee_knocker"


def load() -> str:
    """`uptime`'s load averages (1, 5, 15 min)."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


#: The floor: a viser server with one line of text and no scene, timed the same way in the same browser.
BARE_VISER = """import sys, time, viser
server = viser.ViserServer(host="127.0.0.1", port=int(sys.argv[1]), verbose=False)
server.gui.add_markdown("plan ok")
print(f"bare viser on http://127.0.0.1:{sys.argv[1]}", flush=True)
while True:
    time.sleep(1)
"""


def first_plan(chromium_args: list[str] = CHROMIUM_ARGS) -> dict:
    """`mcplan serve` started; seconds from its URL line to "plan ok" in the page; the same for a
    bare viser server (no scene, one text line) in the same browser (launched with `chromium_args`)."""
    from playwright.sync_api import sync_playwright

    port = 8700 + os.getpid() % 200
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=chromium_args)   # open before, as a user's is
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.add_init_script(COUNT_DRAWS)
            out = served_first_plan(page, port, [sys.executable, "-m", "workbench.cli", "serve", SEQUENCE, "--port", str(port),
                                                 "--no-token"], tab="Sequence", scene=True)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            bare = served_first_plan(page, port + 1, [sys.executable, "-c", BARE_VISER, str(port + 1)])
            out["bare_viser_url_to_text_shown_s"] = bare["url_to_plan_shown_s"]
            out["bare_viser_url_to_text_painted_s"] = bare["url_to_plan_painted_s"]
            return out
        finally:
            browser.close()


def served_first_plan(page, port: int, command: list[str], tab: str | None = None, scene: bool = False) -> dict:
    """Start `command` (it prints its URL), open the URL: seconds to the tab `tab`, then to "plan ok",
    then (`scene`) to the scene drawn (COUNT_DRAWS)."""
    page.add_init_script(MARK_TEXT)
    started = time.perf_counter()
    server = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = None
        for line in server.stdout:
            found = re.search(r"on (http://\S+)", line)
            if found:
                url = found.group(1)
                break
        announced, announced_epoch = time.perf_counter(), time.time()
        if url is None:
            raise RuntimeError("mcplan serve exited without printing its URL")
        page.goto(url)
        if tab is not None:
            page.get_by_role("tab", name=tab).wait_for(timeout=120_000)
        gui = time.perf_counter()
        page.get_by_text("plan ok").first.wait_for(timeout=120_000)
        shown = time.perf_counter()
        page.wait_for_function("window.__mcplanTextPainted !== undefined", timeout=120_000)
        origin = page.evaluate("performance.timeOrigin") / 1e3 - announced_epoch     # page clock -> s after the URL
        painted = origin + page.evaluate("window.__mcplanTextPainted") / 1e3
        out = {"start_to_url_s": round(announced - started, 2), "url_to_gui_shown_s": round(gui - announced, 2),
               "url_to_plan_shown_s": round(shown - announced, 2),
               "url_to_plan_in_dom_s": round(origin + page.evaluate("window.__mcplanTextInDom") / 1e3, 2),
               "url_to_plan_painted_s": round(painted, 2), "bar_s": 1.5, "bar_met": painted <= 1.5}
        if scene:
            page.wait_for_function("window.__mcplanSceneDrawn !== undefined", timeout=120_000)
            out["url_to_scene_drawn_s"] = round(time.perf_counter() - announced, 2)
        return out
    finally:
        server.terminate()
        server.wait(10)


def edits(wb, session, count: int) -> dict:
    wb.editor.segment_dropdown.value = "1"
    handle = wb.editor.targets["LH"]
    base = np.array(handle.value)
    latencies, plan_ms = [], []
    for k in range(count):
        draws = wb.view.draw_count
        started = time.perf_counter()
        handle.value = tuple(base + [0.0, 0.0, 0.02 * (1 if k % 2 == 0 else -1)])
        result = session.wait_for(session.generation, 60.0)
        if not result.ok or wb.view.draw_count == draws:
            raise RuntimeError(f"edit {k} did not produce a new plan: {result.message}")
        latencies.append(1e3 * (wb.view.last_draw_at - started))
        plan_ms.append(1e3 * result.plan.timings_s["total"])
    median = statistics.median(latencies)
    return {"median": round(median, 1), "max": round(max(latencies), 1), "samples": [round(x, 1) for x in latencies],
            "plan_total_ms_median": round(statistics.median(plan_ms), 1), "bar_ms": 150.0, "bar_met": median <= 150.0}


def script_solve(session) -> float:
    from planner_core.dynamic import plan_dynamic

    plan = session.result.plan
    started = time.perf_counter()
    plan_dynamic(plan, session.robot, session.scene)
    return time.perf_counter() - started


def workbench_job(wb, cold: bool, slider_moves: int = 0) -> dict:
    """Press Run (on the spare worker, or as before the fix: a new worker, one thread); phases in s."""
    from workbench.jobs import DynamicJob

    panel = wb.dynamics
    marks: dict[str, float] = {}
    original = panel.on_job_change

    def on_change(state):
        marks.setdefault(state.stage or state.status.value, time.perf_counter())
        original(state)

    if cold:
        request = panel.request(wb.session.result.plan)
        request.options["solver"]["threads"] = 1
        job = DynamicJob(request, on_change=on_change, target=panel.target)
        panel.job = job
        job.start()
    else:
        spare_ready = panel.spare is not None and panel.spare.ready.wait(120.0)
        panel.on_job_change = on_change
        panel.on_run()
        job = panel.job
        if not spare_ready or not job.prewarmed:
            raise RuntimeError("the workbench job did not run on a preloaded worker")
    wb.callback_ms.clear()
    duration = float(wb.session.sequence.times[-1])
    for k in range(slider_moves):
        if not job.running:
            break
        wb.time_slider.value = round(duration * (k % 50) / 50.0 + 0.01, 3)
        time.sleep(0.05)
    state = job.wait(600.0)
    panel.on_job_change = original
    if state.status != "done":
        raise RuntimeError(f"the job ended {state.status}: {state.error}")
    start, request_in = state.started_at, marks.get("loading robot, scene and kinematic plan", state.started_at)
    solving = marks.get("dynamic solve", request_in)
    return {"wall_s": round(state.ended_at - start, 2), "start_to_request_s": round(request_in - start, 2),
            "loading_s": round(solving - request_in, 2), "solve_s": round(state.ended_at - solving, 2),
            "iterations": state.result.report.iterations, "status": str(state.result.report.status),
            "callbacks_ms_max": round(max(wb.callback_ms), 1) if wb.callback_ms else None}


def main(edit_count: int = 8, with_first_plan: bool = True, with_dynamic: bool = True,
         chromium_args: list[str] = CHROMIUM_ARGS) -> dict:
    import viser

    from workbench.app import build_app
    from workbench.session import Session, packaged_sequences

    out = {"sequence": SEQUENCE, "load_at_start": load()}
    if with_first_plan:
        out["chromium_args"] = chromium_args
        out["first_plan"] = first_plan(chromium_args)
    session = Session.open(str(packaged_sequences()[SEQUENCE]))
    server = viser.ViserServer(host="127.0.0.1", port=0)
    wb = build_app(server, session)
    try:
        session.wait_for(0, 60.0)
        if edit_count:
            out["edit_to_draw_ms"] = edits(wb, session, edit_count)
        if with_dynamic:
            wb.dynamics.prewarm()                      # now, not PREWARM_DELAY_S after the plan
            if wb.dynamics.spare is not None:
                wb.dynamics.spare.ready.wait(120.0)    # its preload must not overlap the script's solve
            script = script_solve(session)
            warm = workbench_job(wb, cold=False, slider_moves=100)
            cold = workbench_job(wb, cold=True)
            out["dynamic"] = {"script_s": round(script, 2), "workbench_warm": warm, "workbench_cold_one_thread": cold,
                              "ratio_warm_to_script": round(warm["wall_s"] / script, 2),
                              "ratio_cold_to_script": round(cold["wall_s"] / script, 2), "bar": 1.3,
                              "bar_met": warm["wall_s"] / script <= 1.3}
            out["callback_during_job_ms_max"] = warm["callbacks_ms_max"]
        out["load_at_end"] = load()
        return out
    finally:
        wb.close()
        server.stop()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--edits", type=int, default=8)
    parser.add_argument("--skip-first-plan", action="store_true")
    parser.add_argument("--skip-dynamic", action="store_true")
    parser.add_argument("--json", default=None)
    parser.add_argument("--chromium-args", default=" ".join(CHROMIUM_ARGS),
                        help="the browser's flags, one string (default: %(default)s)")
    args = parser.parse_args()
    result = main(args.edits, not args.skip_first_plan, not args.skip_dynamic, args.chromium_args.split())
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text)

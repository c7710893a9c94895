"""Where a served page's first seconds go, in the bench's chromium (swiftshader); prints JSON per load.

    python bench/page_timeline.py URL [--loads 3] [--steady-trace]

Each load opens URL in a fresh page and reports, in seconds from `goto`: the first websocket
frame (ws_first_s), "plan ok" in the DOM (status_dom_s), the first task after the next animation
frame once it is there (status_painted_s: the page was free to paint it), the first frame issuing
>= 60 draw calls and the frame after it (scene_drawn_s, as bench/workbench.py), and Playwright's
visibility wait (status_visible_s). --steady-trace records a Chrome trace 8-14 s after the status
showed, with no input, and reports the renderer main thread's "Commit" waits (the page's frame
handed to the GPU process; under swiftshader that wait is the frame's drawing): count, median, max.
`uptime`'s load is printed beside each load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.workbench import CHROMIUM, CHROMIUM_ARGS, COUNT_DRAWS  # noqa: E402

MARKS = """(() => {
  window.__marks = {};
  const mark = (k) => { if (!(k in window.__marks)) window.__marks[k] = performance.now(); };
  const watch = new MutationObserver(() => {
    if ((document.body.innerText || "").includes("plan ok") && !("status_dom_s" in window.__marks)) {
      mark("status_dom_s");
      requestAnimationFrame(() => setTimeout(() => mark("status_painted_s"), 0));
    }
  });
  document.addEventListener("DOMContentLoaded", () => watch.observe(document.body, {childList: true, subtree: true, characterData: true}));
})();"""


def commit_waits(trace: Path) -> dict:
    events = json.loads(trace.read_text())
    events = events["traceEvents"] if isinstance(events, dict) else events
    threads = {(e["pid"], e["tid"]): e["args"]["name"] for e in events if e.get("name") == "thread_name"}
    main = [k for k, v in threads.items() if v == "CrRendererMain"]
    waits = [e["dur"] / 1e6 for e in events if e.get("name") == "Commit" and e.get("ph") == "X" and (e["pid"], e["tid"]) in main]
    return {"commits": len(waits), "commit_median_s": round(statistics.median(waits), 3) if waits else None,
            "commit_max_s": round(max(waits), 2) if waits else None}


def one_load(browser, url: str, steady_trace: bool) -> dict:
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.add_init_script(MARKS)
    page.add_init_script(COUNT_DRAWS)
    frames: list[float] = []
    page.on("websocket", lambda ws: ws.on("framereceived", lambda _: frames.append(time.perf_counter())))
    started = time.perf_counter()
    page.goto(url)
    page.get_by_text("plan ok").first.wait_for(timeout=120_000)
    out = {"load": " ".join(f"{x:.1f}" for x in os.getloadavg()), "status_visible_s": round(time.perf_counter() - started, 2)}
    page.wait_for_function("window.__mcplanSceneDrawn !== undefined", timeout=120_000)
    origin = page.evaluate("performance.timeOrigin") / 1e3 - (time.time() - time.perf_counter())   # perf_counter at origin
    marks = page.evaluate("window.__marks")
    out.update({k: round(v / 1e3 + origin - started, 2) for k, v in marks.items()})
    out["scene_drawn_s"] = round(page.evaluate("window.__mcplanSceneDrawn") / 1e3 + origin - started, 2)
    out["ws_first_s"] = round(frames[0] - started, 2) if frames else None
    if steady_trace:
        time.sleep(8.0)
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "trace.json"
            browser.start_tracing(page=page, path=str(path), categories=["devtools.timeline", "disabled-by-default-devtools.timeline"])
            time.sleep(6.0)
            browser.stop_tracing()
            out.update(commit_waits(path))
    page.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("url")
    parser.add_argument("--loads", type=int, default=3)
    parser.add_argument("--steady-trace", action="store_true")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            for _ in range(args.loads):
                print(json.dumps(one_load(browser, args.url, args.steady_trace)), flush=True)
        finally:
            browser.close()


if __name__ == "__main__":
    main()

"""Workbench latency bench (prints JSON).

edit_to_draw_ms: from a target edit (the LH target of segment 1 moved by ±2 cm through its GUI
handle, as a browser edit arrives) to the new trajectory sent to the browser (SceneView draw done),
on the G1 knee-knocker; bar ≤ 250 ms median.
callback_during_job_ms: durations of time-slider callbacks (pose the robot, move markers) while a
dynamic job runs in its worker process; bar: none over 50 ms.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

# this file is named like the package: drop bench/ from the path so `workbench` is the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import viser  # noqa: E402

from workbench.app import build_app  # noqa: E402
from workbench.session import Session, packaged_sequences


def main(edits: int = 8, slider_moves: int = 100, target: str = "planner_core.dynamic:plan_dynamic") -> dict:
    session = Session.open(str(packaged_sequences()["g1_knee_knocker"]))
    server = viser.ViserServer(host="127.0.0.1", port=0)
    wb = build_app(server, session, dynamic_target=target)
    try:
        session.wait_for(0, 60.0)
        wb.editor.segment_dropdown.value = "1"
        handle = wb.editor.targets["LH"]
        base = np.array(handle.value)
        latencies, plan_ms, stages = [], [], []
        for k in range(edits):
            draws = wb.view.draw_count
            started = time.perf_counter()
            handle.value = tuple(base + [0.0, 0.0, 0.02 * (1 if k % 2 == 0 else -1)])
            result = session.wait_for(session.generation, 60.0)
            if not result.ok or wb.view.draw_count == draws:
                raise RuntimeError(f"edit {k} did not produce a new plan: {result.message}")
            latencies.append(1e3 * (wb.view.last_draw_at - started))
            plan_ms.append(1e3 * result.plan.timings_s["total"])
            stages.append({k2: round(1e3 * v, 1) for k2, v in result.plan.timings_s.items()})
        wb.callback_ms.clear()
        wb.dynamics.on_run()
        time.sleep(3.0)   # the worker is loading, planning and solving: CPU-bound in its own process
        job_status = wb.dynamics.job.state.status if wb.dynamics.job else "none"
        duration = float(session.sequence.times[-1])
        for k in range(slider_moves):
            if wb.dynamics.job is None or not wb.dynamics.job.running:
                break
            wb.time_slider.value = round(duration * (k % 50) / 50.0 + 0.01, 3)
            time.sleep(0.05)
        measured_during_job = len(wb.callback_ms)
        iterations = wb.dynamics.job.state.iteration if wb.dynamics.job else 0
        if wb.dynamics.job is not None and wb.dynamics.job.running:
            wb.dynamics.job.cancel()
        out = {
            "sequence": "g1_knee_knocker",
            "edit_to_draw_ms": {"median": round(statistics.median(latencies), 1), "max": round(max(latencies), 1),
                                "samples": [round(x, 1) for x in latencies]},
            "edit_bar_ms": 250.0,
            "edit_bar_met": statistics.median(latencies) <= 250.0,
            "plan_total_ms_median": round(statistics.median(plan_ms), 1),
            "plan_stages_ms_last": stages[-1],
            "callback_during_job_ms": {"count": measured_during_job,
                                       "max": round(max(wb.callback_ms), 2) if wb.callback_ms else None,
                                       "median": round(statistics.median(wb.callback_ms), 2) if wb.callback_ms else None},
            "callback_bar_ms": 50.0,
            "callback_bar_met": bool(wb.callback_ms) and max(wb.callback_ms) <= 50.0,
            "job": {"target": target, "status_when_measured": job_status, "iterations_reached": iterations,
                    "error": (wb.dynamics.job.state.error or "").splitlines()[0] if wb.dynamics.job and wb.dynamics.job.state.error else None},
        }
        return out
    finally:
        wb.close()
        server.stop()


if __name__ == "__main__":
    print(json.dumps(main(), indent=1))

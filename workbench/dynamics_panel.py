"""The Dynamics tab: run and cancel the dynamic stage in its worker process (workbench.jobs), its
progress, a compact summary of the result with the full report in a collapsed folder, and the plots.

A worker process is spawned ahead of the next job with the robot and scene loaded, so that Run
starts solving at once: PREWARM_DELAY_S after a plan that needs one (`schedule_prewarm`: its imports
take a core for seconds, and the first page, opened at the URL, loads meanwhile), and at once after
every job (`prewarm`). Run before the spare exists spawns its own worker.

The result belongs to the kinematic plan it was solved from: `generation` is that plan's session
generation. Any later edit makes the result stale (`stale`): the summary, the status and the export
say so, and the export leaves a stale result out. The panel knows the workbench only through
`PanelHost` (workbench.host).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from planner_core.dynamic.options import DynamicOptions
from planner_core.dynamic.result import DynamicPlan

from .dynamic_summary import BAD, BUSY, STALE, badge, report_markdown, summary_markdown
from .guard import guarded
from .host import PanelHost
from .jobs import ACTIVE, DynamicJob, JobRequest, JobState, JobStatus, Worker, warm_key
from .plots import Plots

#: s between a plan that needs a spare worker and its spawn (docs/benchmarks.md, the first page load).
PREWARM_DELAY_S = 10.0


class DynamicsPanel:
    """The Dynamics tab's handles and the latest dynamic result (`result`, None until one is done)."""

    def __init__(self, host: PanelHost, target: str, on_result: Callable[[DynamicPlan | None], None]):
        self.host, self.target, self.on_result = host, target, on_result
        self.syncing = 0
        self.job: DynamicJob | None = None
        self.result: DynamicPlan | None = None
        self.generation = -1           # session generation of the kinematic plan `result` was solved from
        self.job_generation = -1       # that of the running job
        self.wall_s = 0.0
        self.iteration_budget = DynamicOptions().solver.max_iterations   # for the progress bar
        self.cancel_requested_at = 0.0
        self.spare: Worker | None = None     # the worker the next job runs on
        self._spare_lock = threading.Lock()
        self._prewarm_timer: threading.Timer | None = None
        self._closed = False
        gui = host.server.gui
        self.run_button = gui.add_button("Run dynamics", icon="player-play", color="green")
        self.run_button.on_click(lambda _: self.on_run())
        self.cancel_button = gui.add_button("Cancel", icon="player-stop", color="red", disabled=True)
        self.cancel_button.on_click(lambda _: self.on_cancel())
        self.progress = gui.add_progress_bar(0.0, animated=False)
        self.job_status = gui.add_markdown("No dynamic job yet.")
        with gui.add_folder("Full report", expand_by_default=False) as self.report_folder:
            self.report = gui.add_markdown("No dynamic result yet.")
        self.plots = Plots(host.server)

    def set_status(self, text: str, error: bool = False) -> None:
        self.host.set_status(text, error=error)

    @property
    def stale(self) -> bool:
        """A result exists and the sequence was edited after the plan it was solved from."""
        return self.result is not None and self.host.session.generation != self.generation

    def fresh_result(self) -> DynamicPlan | None:
        """The result if it still belongs to the current kinematic plan, else None."""
        return None if self.stale else self.result

    def clear(self) -> None:
        """Robot or scene replaced: the result no longer applies."""
        self.result = None
        self.job_status.content = "No dynamic job yet."
        self.report.content = "No dynamic result yet."

    def refresh(self) -> None:
        """Redraw the summary (after an edit it says the result is stale)."""
        if self.result is not None and (self.job is None or not self.job.running):
            self.job_status.content = summary_markdown(self.result.report, self.wall_s, self.stale)

    def request(self, plan) -> JobRequest:
        """The job request for kinematic `plan`, with the robot's default dynamic options (those of
        `mcplan plan --dynamic` and bench/dynamic.py: the same solve as from a script)."""
        session = self.host.session
        options = DynamicOptions.for_robot(session.robot)
        return JobRequest.for_plan(plan, where=session.path, robot_path=session.robot_path, options=options.to_dict())

    def key(self) -> tuple:
        session = self.host.session
        return warm_key(session.sequence.robot, session.sequence.environment, session.robot_path)

    def needs_spare(self) -> bool:
        """No worker suited to the current robot and scene waits, and no job runs (they would share
        the cores)."""
        spare = self.spare
        busy = self.job is not None and self.job.running
        return not busy and (spare is None or not spare.suits(self.target, self.key()))

    def prewarm(self) -> None:
        """Spawn the next job's worker, preloading the current plan's robot and scene, if needed."""
        result = self.host.session.result
        if result is None or result.plan is None or not self.needs_spare():
            return
        request = self.request(result.plan)
        with self._spare_lock:
            if self._closed:
                return
            if self.spare is not None:
                self.spare.stop()
            self.spare = Worker.spawn(self.target, request)

    def schedule_prewarm(self, delay_s: float = PREWARM_DELAY_S) -> None:
        """`prewarm` in `delay_s` s (replacing one already scheduled)."""
        with self._spare_lock:
            if self._prewarm_timer is not None:
                self._prewarm_timer.cancel()
            self._prewarm_timer = threading.Timer(delay_s, self.prewarm)
            self._prewarm_timer.daemon = True
            self._prewarm_timer.start()

    def take_spare(self) -> Worker | None:
        """The waiting worker if it suits the current robot and scene (else it is stopped)."""
        with self._spare_lock:
            spare, self.spare = self.spare, None
        if spare is not None and not spare.suits(self.target, self.key()):
            spare.stop()
            return None
        return spare

    def close(self) -> None:
        if self.job is not None and self.job.running:
            self.job.cancel()
        with self._spare_lock:
            self._closed = True
            if self._prewarm_timer is not None:
                self._prewarm_timer.cancel()
            if self.spare is not None:
                self.spare.stop()
                self.spare = None

    @guarded
    def on_run(self) -> None:
        if self.job is not None and self.job.running:
            return
        result = self.host.session.result
        if result is None or result.plan is None:
            raise ValueError("no kinematic plan to start from: fix the sequence first")
        self.run_button.disabled = True
        try:
            request = self.request(result.plan)
            self.iteration_budget = DynamicOptions.from_dict(request.options).solver.max_iterations
            self.job_generation = result.generation
            self.job = DynamicJob(request, on_change=self.on_job_change, target=self.target, worker=self.take_spare())
            self.plots.show_cost([])
            self.job.start()
            self.cancel_button.disabled = False
        except BaseException:
            self.run_button.disabled = False
            raise

    @guarded
    def on_cancel(self) -> None:
        job = self.job
        self.cancel_requested_at = time.perf_counter()
        if job is not None:
            self.job_status.content = "cancelling…"
            threading.Thread(target=job.cancel, name="mcplan-cancel", daemon=True).start()

    def on_job_change(self, state: JobState) -> None:
        """Runs on the job's poll thread: progress bar, summary, plots, playback data."""
        if state.status in ACTIVE:
            iteration = f"iteration {state.iteration}, cost {state.cost:.4g}" if state.history else state.stage or "starting"
            self.job_status.content = f"{badge('RUNNING', BUSY)} dynamic job: {iteration}"
            self.progress.value = float(min(100.0, 100.0 * state.iteration / self.iteration_budget))
            if state.history and len(state.history) % 2 == 0:
                self.plots.show_cost(state.history)
            return
        self.run_button.disabled = False
        self.cancel_button.disabled = True
        if state.status is JobStatus.DONE:
            self.progress.value = 100.0
            self.result, self.generation = state.result, self.job_generation
            self.wall_s = state.ended_at - state.started_at
            self.plots.show_result(state.result, self.host.session.robot.torque_limit)
            self.job_status.content = summary_markdown(state.result.report, self.wall_s, self.stale)
            self.report.content = report_markdown(state.result.report)
            self.on_result(state.result)
        elif state.status is JobStatus.CANCELLED:
            self.job_status.content = f"{badge('CANCELLED', STALE)} dynamic job cancelled after {state.iteration} iterations"
        else:
            first = (state.error or "unknown error").strip().splitlines()[0]
            self.job_status.content = f"{badge('FAILED', BAD)} dynamic job failed: {first}"
        self.plots.show_cost(state.history)
        threading.Thread(target=self.prewarm, name="mcplan-prewarm", daemon=True).start()

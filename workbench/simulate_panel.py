"""The Simulate part of the Dynamics tab: the current dynamic result replayed in MuJoCo under the
whole-body controller (workbench.simulate_job) as a background job in a worker process
(workbench.jobs, the dynamic job's machinery), its progress and verdict, the simulated robot for
the ghost that follows the time slider, and plots of its tracking errors and contact forces.

The simulation belongs to the dynamic result it was run on (`source`): after an edit, or a new
dynamic result, it is stale (the text says so and the ghost turns grey). Simulate is offered only
for a current dynamic result.
"""

from __future__ import annotations

import threading
from typing import Callable

from .dynamic_summary import BAD, BUSY, GOOD, STALE, badge
from .guard import guarded
from .jobs import ACTIVE, DynamicJob, JobRequest, JobState, JobStatus
from .plots import SimulationPlots
from .simulate_job import TARGET, SimulatedMotion

NO_SIMULATION = "No simulation yet: run dynamics, then Simulate."


class SimulatePanel:
    """Handles of the Simulate controls and the latest simulation (`result`, None until one is done).
    `host` is the workbench (session, dynamics panel, status); `on_result` runs on the job's thread."""

    def __init__(self, host, on_result: Callable[[SimulatedMotion], None], target: str = TARGET, order: float | None = None):
        self.host, self.on_result, self.target = host, on_result, target
        self.syncing = 0
        self.job: DynamicJob | None = None
        self.result: SimulatedMotion | None = None
        self.source = None          # the DynamicPlan `result` simulates
        self._job_source = None
        gui = host.server.gui
        with gui.add_folder("Simulation (MuJoCo)", order=order):
            self.run_button = gui.add_button("Simulate", icon="player-track-next", disabled=True)
            self.run_button.on_click(lambda _: self.on_simulate())
            self.cancel_button = gui.add_button("Cancel simulation", icon="player-stop", color="red", disabled=True)
            self.cancel_button.on_click(lambda _: self.on_cancel())
            self.text = gui.add_markdown(NO_SIMULATION)
            self.plots = SimulationPlots(gui)

    def set_status(self, text: str, error: bool = False) -> None:
        self.host.set_status(text, error=error)

    @property
    def stale(self) -> bool:
        """A simulation exists and its dynamic result is no longer the current one (an edit made it
        stale, or dynamics ran again)."""
        return self.result is not None and self.host.dynamics.fresh_result() is not self.source

    @property
    def running(self) -> bool:
        return self.job is not None and self.job.running

    def summary(self) -> str:
        if self.result is None:
            return NO_SIMULATION
        verdict = self.result.verdict()
        word = badge("CROSSED", GOOD) if self.result.crossed else badge("DID NOT CROSS", BAD)
        text = f"{word} simulation: {verdict} (MuJoCo, {self.result.wall_seconds:.0f} s wall); the ghost shows it"
        return f"{badge('STALE', STALE)} {text}; the sequence changed since: run dynamics and simulate again" if self.stale else text

    def refresh(self) -> None:
        """Offer Simulate for a current dynamic result; say whether the simulation is still current."""
        dynamics = self.host.dynamics
        busy = self.running or (dynamics.job is not None and dynamics.job.running)
        self.run_button.disabled = busy or dynamics.fresh_result() is None
        if not self.running:
            self.text.content = self.summary()

    def clear(self) -> None:
        """Robot or scene replaced: the simulation no longer applies."""
        self.result = None
        self.plots.hide()
        self.refresh()

    def close(self) -> None:
        if self.running:
            self.job.cancel()

    @guarded
    def on_simulate(self) -> None:
        if self.running:
            return
        dynamics, session = self.host.dynamics, self.host.session
        dynamic = dynamics.fresh_result()
        if dynamic is None or session.result is None or session.result.plan is None:
            raise ValueError("no current dynamic result to simulate: run dynamics first")
        if dynamics.job is not None and dynamics.job.running:
            raise ValueError("a dynamic job is running: simulate its result once it is done")
        self.run_button.disabled = True
        request = JobRequest.for_plan(session.result.plan, where=session.path, robot_path=session.robot_path,
                                      dynamic=dynamic.to_json_dict())
        self._job_source = dynamic
        self.job = DynamicJob(request, on_change=self.on_job_change, target=self.target, result_type=SimulatedMotion)
        self.job.start()
        self.cancel_button.disabled = False

    @guarded
    def on_cancel(self) -> None:
        if self.job is not None:
            self.text.content = "cancelling the simulation…"
            threading.Thread(target=self.job.cancel, name="mcplan-simulate-cancel", daemon=True).start()

    def on_job_change(self, state: JobState) -> None:
        """Runs on the job's poll thread: progress, then the verdict in the status and the ghost."""
        if state.status in ACTIVE:
            where = f"t = {state.cost:.1f} s ({state.iteration} %)" if state.history else state.stage or "starting"
            self.text.content = f"{badge('SIMULATING', BUSY)} {where}"
            return
        self.cancel_button.disabled = True
        if state.status is JobStatus.DONE:
            self.result, self.source = state.result, self._job_source
            self.on_result(self.result)          # the ghost first, then the verdict that points at it
            self.plots.show(self.result)
            self.set_status(f"{badge('CROSSED', GOOD) if self.result.crossed else badge('DID NOT CROSS', BAD)} "
                            f"simulation: {self.result.verdict()}", error=not self.result.crossed)
        elif state.status is JobStatus.CANCELLED:
            self.text.content = f"{badge('CANCELLED', STALE)} simulation cancelled"
        else:
            first = (state.error or "unknown error").strip().splitlines()[0]
            self.text.content = f"{badge('FAILED', BAD)} simulation failed: {first}"
        self.refresh()

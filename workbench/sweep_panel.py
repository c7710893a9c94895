"""The workbench's Sweep tab: open a results folder of `mcplan sweep`, pick a point, and its inputs
load into the scene and re-plan (a point's plan is the same wherever it is planned). The folder and
the point's files pass the Files tab's Workspace rules: only inside the work folder."""

from __future__ import annotations

from pathlib import Path

from planner_core.sweep.points import SEQUENCE_FILE
from planner_core.sweep.report import outcome, sweep_layout

from .guard import guarded

NO_POINT = "(open a results folder)"


class SweepPanel:
    def __init__(self, wb, tabs):
        self.wb, self.syncing = wb, 0
        self.rows: dict[str, dict] = {}
        self.out: Path | None = None
        gui = wb.server.gui
        with tabs.add_tab("Sweep"):
            self.folder = gui.add_text("Results folder", "")
            self.open_button = gui.add_button("Open results", icon="folder-open")
            self.open_button.on_click(lambda _: self.on_open())
            self.points = gui.add_dropdown("Point", options=[NO_POINT], initial_value=NO_POINT)
            self.points.on_update(lambda _: self.on_point())
            self.info = gui.add_markdown("")

    def set_status(self, text: str, error: bool = False) -> None:
        self.wb.set_status(text, error)

    @guarded
    def on_open(self) -> None:
        out = self.wb.editor.files.workspace.for_folder(self.folder.value)
        stages, parameters, rows = sweep_layout(out)
        labels = {}
        for row in rows:
            values = ", ".join(f"{p} {row[p]:.4g}" if isinstance(row[p], float) else f"{p} {row[p]}" for p in parameters)
            labels[f"{row['point']} · {values} · {outcome(row, stages)}"] = row
        self.out, self.rows, self.stages = out, labels, stages
        self.syncing += 1
        try:
            self.points.options = [NO_POINT, *labels]
            self.points.value = NO_POINT
        finally:
            self.syncing -= 1
        self.info.content = f"{len(rows)} points in {out}"

    @guarded
    def on_point(self) -> None:
        row = self.rows.get(self.points.value)
        if row is None or self.out is None:
            return
        details = "; ".join(row[f"{s}.detail"] for s in self.stages if row.get(f"{s}.detail"))
        self.info.content = f"**{outcome(row, self.stages)}** {details}"
        files = self.wb.editor.files
        files.open_path(files.workspace.for_open(str(self.out / "points" / row["point"] / SEQUENCE_FILE)))

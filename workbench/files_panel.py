"""The Files tab: robot / environment / packaged-sequence pickers, and Open / Save of sequence files.

Every name typed in the File field passes the Workspace rules (workbench.files) before anything is
read or written. Save writes a new file in the work folder by default; over a packaged file (a source
checkout's `environments/sequences/`) only after the Overwrite button of a confirmation dialog. The
saved document is the one the sequence came from, edited (workbench.seqfile: comments kept).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from planner_core.sequence import parse_sequence

from . import seqfile
from .files import SaveTarget, Workspace
from .guard import guarded
from .host import PanelHost
from .session import packaged_environments, packaged_robots, packaged_sequences, resolve_sequence_path


def _reference_name(reference: str) -> str:
    return Path(reference).stem if reference.endswith(".toml") else reference


class FilesPanel:
    """The Files tab; `reset_selection` is called before an opened sequence replaces the current one."""

    def __init__(self, wb: PanelHost, workspace: Workspace, reset_selection: Callable[[], None]):
        self.wb, self.workspace, self.reset_selection = wb, workspace, reset_selection
        self.syncing = 0
        self.pending: SaveTarget | None = None     # a save over a packaged file awaiting confirmation
        self.confirm_dialog = None
        self.overwrite_button = self.cancel_overwrite_button = None
        gui = wb.server.gui
        self.robot_dropdown = gui.add_dropdown("Robot", options=packaged_robots(), initial_value=None)
        self.robot_dropdown.on_update(lambda _: self.on_robot())
        self.env_dropdown = gui.add_dropdown("Environment", options=packaged_environments(), initial_value=None)
        self.env_dropdown.on_update(lambda _: self.on_environment())
        self.sequence_dropdown = gui.add_dropdown("Packaged sequence", options=["(choose)"] + list(packaged_sequences()),
                                                  initial_value="(choose)")
        self.sequence_dropdown.on_update(lambda _: self.on_packaged_sequence())
        self.path = gui.add_text("File", workspace.suggested_name(wb.session.path),
                                 hint=f"a *.seq.toml name in the work folder {workspace.workdir}")
        self.open_button = gui.add_button("Open", icon="folder-open")
        self.open_button.on_click(lambda _: self.on_open())
        self.save_button = gui.add_button("Save", icon="device-floppy")
        self.save_button.on_click(lambda _: self.on_save())
        gui.add_markdown(f"Work folder: `{workspace.workdir}`")

    def set_status(self, text: str, error: bool = False) -> None:
        self.wb.set_status(text, error=error)

    @property
    def session(self):
        return self.wb.session

    def sync(self, sequence) -> None:
        """Show the sequence's robot and environment in the pickers (their callbacks ignore it)."""
        self.syncing += 1
        try:
            for dropdown, reference in ((self.robot_dropdown, sequence.robot), (self.env_dropdown, sequence.environment)):
                if _reference_name(reference) in dropdown.options:
                    dropdown.value = _reference_name(reference)
        finally:
            self.syncing -= 1

    def _show_path(self, text: str) -> None:
        self.syncing += 1
        try:
            self.path.value = text
        finally:
            self.syncing -= 1

    # -- pickers ------------------------------------------------------------------------------
    @guarded
    def on_robot(self) -> None:
        name = self.robot_dropdown.value
        if name and name != _reference_name(self.session.sequence.robot):
            self.wb.switch_inputs(seqfile.set_robot_environment(self.session.sequence, robot=name))

    @guarded
    def on_environment(self) -> None:
        name = self.env_dropdown.value
        if name and name != _reference_name(self.session.sequence.environment):
            self.wb.switch_inputs(seqfile.set_robot_environment(self.session.sequence, environment=name))

    @guarded
    def on_packaged_sequence(self) -> None:
        name = self.sequence_dropdown.value
        if name in packaged_sequences():
            self.open_path(resolve_sequence_path(name))

    # -- open ---------------------------------------------------------------------------------
    @guarded
    def on_open(self) -> None:
        self.open_path(self.workspace.for_open(self.path.value))

    def open_path(self, path: Path) -> None:
        """Load the sequence at `path` (a checked real path); its robot and environment files too
        must lie where the workbench may read."""
        sequence = parse_sequence(path)
        self.workspace.check_reference(sequence.robot, str(path), "robot")
        self.workspace.check_reference(sequence.environment, str(path), "environment")
        self.reset_selection()
        self._show_path(self.workspace.suggested_name(path))
        self.wb.switch_inputs(sequence)
        self.wb.set_status(f"opened {self.workspace.display(path)}")

    # -- save ---------------------------------------------------------------------------------
    @guarded
    def on_save(self) -> Path | None:
        target = self.workspace.for_save(self.path.value)
        if target.packaged and target.exists:
            self.ask_overwrite(target)
            return None
        return self.write(target)

    def write(self, target: SaveTarget) -> Path:
        source = self.session.path
        saved = seqfile.save_sequence(self.session.sequence, target.path, original=source)
        self.session.path = saved
        self._show_path(self.workspace.display(saved))
        self.wb.set_status(f"saved {self.workspace.display(saved)}")
        return saved

    def ask_overwrite(self, target: SaveTarget) -> None:
        self.close_dialog()
        self.pending = target
        gui = self.wb.server.gui
        self.confirm_dialog = gui.add_modal("Overwrite a packaged sequence?")
        with self.confirm_dialog:
            gui.add_markdown(f"`{self.workspace.display(target.path)}` is one of mcplan's packaged sequences. "
                             "Overwrite it, or cancel and save under another name?")
            self.overwrite_button = gui.add_button("Overwrite", color="red")
            self.overwrite_button.on_click(lambda _: self.on_overwrite())
            self.cancel_overwrite_button = gui.add_button("Cancel")
            self.cancel_overwrite_button.on_click(lambda _: self.on_cancel_overwrite())
        self.wb.set_status(f"{self.workspace.display(target.path)} is packaged: confirm to overwrite it")

    def close_dialog(self) -> None:
        if self.confirm_dialog is not None:
            self.confirm_dialog.close()
        self.confirm_dialog = self.overwrite_button = self.cancel_overwrite_button = None

    @guarded
    def on_overwrite(self) -> None:
        target, self.pending = self.pending, None
        self.close_dialog()
        if target is not None:    # checked again: the folder may have changed while the dialog was open
            self.write(self.workspace.for_save(str(target.path)))

    @guarded
    def on_cancel_overwrite(self) -> None:
        self.pending = None
        self.close_dialog()
        self.wb.set_status("save cancelled")

"""`PanelHost`: what the GUI panels (Editor, FilesPanel) need from the workbench that holds them, so
that they never import workbench.app."""

from __future__ import annotations

from typing import Protocol

import viser

from planner_core.sequence import MotionSequence

from .session import Session


class PanelHost(Protocol):
    server: viser.ViserServer
    session: Session
    time: float   # the time slider's value (s)

    def set_status(self, text: str, error: bool = False) -> None: ...

    def switch_inputs(self, sequence: MotionSequence) -> None: ...

    def seek(self, t: float) -> None:
        """Move the time slider (and the scene) to t (s)."""

"""`guarded`: GUI callbacks never raise into viser's thread pool; their errors reach the status line.

Every panel whose methods are decorated (Workbench, Editor, FilesPanel) has `syncing` (> 0 while it
writes its own handles, whose update callbacks are then ignored) and `set_status(text, error)`.
"""

from __future__ import annotations

import functools
import traceback

from planner_core.errors import PlannerError


def action_name(method) -> str:
    """"on_download_json" → "download json": how the status names the action that failed."""
    return method.__name__.removeprefix("on_").replace("_", " ")


def guarded(method):
    """Run a GUI callback; skip it while its panel syncs; show any exception in the status."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        if self.syncing:
            return None
        try:
            return method(self, *args, **kwargs)
        except (PlannerError, ValueError, OSError) as error:
            text = f"**{action_name(method)}:** {error}"
        except Exception as error:  # a bug: show it, keep the server alive
            traceback.print_exc()
            text = f"**internal error in {action_name(method)}:** {type(error).__name__}: {error}"
        try:
            self.set_status(text, error=True)
        except Exception:           # the status itself failed: the terminal still shows it
            traceback.print_exc()
        return None

    return wrapper

"""`guarded`: GUI callbacks never raise into viser's thread pool; their errors go to the status line.

A guarded method's object provides `syncing` (non-zero while it writes GUI values itself: those
updates are not user edits and are ignored) and `set_status(text, error)`.
"""

from __future__ import annotations

import functools
import traceback
from typing import Protocol

from planner_core.errors import PlannerError


class StatusOwner(Protocol):
    syncing: int

    def set_status(self, text: str, error: bool = False) -> None: ...


def guarded(method):
    """Run a GUI callback; ignore it while the owner syncs; show any exception in the status line."""

    @functools.wraps(method)
    def wrapper(self: StatusOwner, *args, **kwargs):
        if self.syncing:
            return None
        try:
            return method(self, *args, **kwargs)
        except (PlannerError, ValueError, OSError) as error:
            self.set_status(f"**{method.__name__}:** {error}", error=True)
        except Exception as error:  # a bug: show it, keep the server alive
            traceback.print_exc()
            self.set_status(f"**internal error in {method.__name__}:** {type(error).__name__}: {error}", error=True)
        return None

    return wrapper

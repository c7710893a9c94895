"""The user's cache folder for what is derived from model files and costly to recompute
($XDG_CACHE_HOME/mcplan, else ~/.cache/mcplan), and arrays stored in it by content key.

A cached array is an optimisation only: a missing, unreadable or unwritable entry is recomputed,
never an error. Entries are written atomically (a temporary file per process, then a rename), so
that workers filling the same entry at once never read a half-written file.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Callable

import numpy as np


def user_cache_dir() -> Path:
    """$XDG_CACHE_HOME/mcplan, else ~/.cache/mcplan (not created here)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mcplan"


def writable(folder: Path) -> bool:
    """Whether `folder` exists and is writable, or can be created inside a writable folder."""
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    return existing.is_dir() and os.access(existing, os.W_OK)


def content_key(*parts: bytes | str) -> str:
    """A hex digest of `parts` (what the cached value is a function of, a version string first)."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode() if isinstance(part, str) else part)
        digest.update(b"\0")
    return digest.hexdigest()


def cached_array(kind: str, key: str, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """The array stored under `kind/key` in the user cache, else `compute()`, stored there for next time."""
    path = user_cache_dir() / kind / f"{key}.npy"
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        pass
    array = np.asarray(compute())
    if writable(path.parent):
        temporary = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npy")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.save(temporary, array, allow_pickle=False)
            os.replace(temporary, path)
        except OSError:
            temporary.unlink(missing_ok=True)
    return array

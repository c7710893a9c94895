"""Which files the workbench may open and save: its work folder, and the packaged folders read-only.

A browser client names files by text, so every name passes `Workspace` before anything is read or
written. Rules: a relative name is taken in the work folder (`mcplan serve --workdir`, default the
current directory); the file, after every symbolic link is followed, must lie in the work folder or
(open only) in a packaged folder; only `*.seq.toml` / `*.toml` / `*.plan.json` names, no hidden
files or folders, no `~`; what is opened must be a regular file of at most MAX_OPEN_BYTES; a save
needs an existing folder, never replaces anything but a regular file, and goes over a packaged file
only when the caller confirms it (packaged folders inside the work folder, as in a source checkout;
those outside it are never written). Refusals are SpecError naming the name as typed and the rule,
never anything read from the file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from planner_core.errors import SpecError

SEQUENCE_SUFFIXES = (".seq.toml", ".toml")
PLAN_SUFFIXES = (".plan.json",)
ALLOWED_SUFFIXES = SEQUENCE_SUFFIXES + PLAN_SUFFIXES
MAX_OPEN_BYTES = 1 << 20          # a sequence file is a few kB
MAX_NAME_CHARS = 1024


@dataclass(frozen=True)
class SaveTarget:
    """Where a save goes: the real path (links followed), and whether it overwrites a packaged file."""

    path: Path
    packaged: bool
    exists: bool


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or path.is_relative_to(folder)


@dataclass(frozen=True)
class Workspace:
    """The work folder and the packaged folders, all resolved (absolute, no links)."""

    workdir: Path
    packaged: tuple[Path, ...]

    @classmethod
    def at(cls, workdir: str | Path | None = None) -> "Workspace":
        """The work folder `workdir` (default: the current directory) and mcplan's packaged folders."""
        from planner_core.robot.model_files import robots_dir
        from planner_core.scene import environments_dir

        folder = Path(os.path.realpath(Path(workdir or os.getcwd()).expanduser()))
        if not folder.is_dir():
            raise SpecError(str(workdir), "--workdir", "not a folder")
        packaged = tuple(Path(os.path.realpath(p)) for p in (environments_dir(), robots_dir()))
        return cls(workdir=folder, packaged=packaged)

    # -- the rules ------------------------------------------------------------------------------
    def _locate(self, name: str, suffixes: tuple[str, ...]) -> tuple[Path, Path]:
        """(the path as named, the real path) after the name rules; nothing is read."""
        text = str(name).strip()
        if not text:
            raise SpecError("<file name>", "<file>", "no file name given")
        if len(text) > MAX_NAME_CHARS or "\x00" in text:
            raise SpecError(text[:80], "<file>", "not a usable file name")
        if text.startswith("~"):
            raise SpecError(text, "<file>", f"'~' is not expanded: name a file in the work folder {self.workdir}")
        named = Path(text) if Path(text).is_absolute() else self.workdir / text
        if not any(named.name.endswith(s) and len(named.name) > len(s) for s in suffixes):
            raise SpecError(text, "<file>", f"only {' / '.join('*' + s for s in suffixes)} files")
        real = Path(os.path.realpath(named))
        root = next((folder for folder in (self.workdir,) + self.packaged if _inside(real, folder)), None)
        if root is None:
            raise SpecError(text, "<file>", f"outside the work folder {self.workdir} (start `mcplan serve --workdir` elsewhere)")
        if any(part.startswith(".") for part in real.relative_to(root).parts):
            raise SpecError(text, "<file>", "hidden files and folders are not used")
        return named, real

    def packaged_path(self, real: Path) -> bool:
        return any(_inside(real, folder) for folder in self.packaged)

    def for_open(self, name: str, suffixes: tuple[str, ...] = SEQUENCE_SUFFIXES) -> Path:
        """The real path of a file the workbench may read."""
        _, real = self._locate(name, suffixes)
        if not real.exists():
            raise SpecError(name, "<file>", "no such file")
        if not real.is_file():
            raise SpecError(name, "<file>", "not a regular file")
        if real.stat().st_size > MAX_OPEN_BYTES:
            raise SpecError(name, "<file>", f"larger than {MAX_OPEN_BYTES >> 10} kB")
        return real

    def for_folder(self, name: str) -> Path:
        """The real path of a folder inside the work folder that the workbench may read (a sweep's
        results)."""
        text = str(name).strip()
        if not text or len(text) > MAX_NAME_CHARS or "\x00" in text:
            raise SpecError(text[:80] or "<folder name>", "<folder>", "not a usable folder name")
        named = Path(text) if Path(text).is_absolute() else self.workdir / text
        real = Path(os.path.realpath(named))
        if not _inside(real, self.workdir):
            raise SpecError(text, "<folder>", f"outside the work folder {self.workdir}")
        if any(part.startswith(".") for part in real.relative_to(self.workdir).parts):
            raise SpecError(text, "<folder>", "hidden files and folders are not used")
        if not real.is_dir():
            raise SpecError(text, "<folder>", "not a folder")
        return real

    def check_reference(self, reference: str, where: str, field: str) -> None:
        """A robot or environment a sequence names by path must lie where the workbench may read."""
        if reference.endswith(".toml") or "/" in reference:
            try:
                self.for_open(reference, (".toml",))
            except SpecError as error:
                raise SpecError(where, field, f"{reference}: {error.problem}") from None

    def for_save(self, name: str, suffixes: tuple[str, ...] = SEQUENCE_SUFFIXES) -> SaveTarget:
        """Where a save of `name` writes; refused outside the work folder and into read-only folders."""
        _, real = self._locate(name, suffixes)
        packaged = self.packaged_path(real)
        if not _inside(real, self.workdir):
            raise SpecError(name, "<file>", "packaged files are read-only; save in the work folder")
        if not real.parent.is_dir():
            raise SpecError(name, "<file>", f"no folder {real.parent.relative_to(self.workdir) or '.'} in the work folder")
        exists = real.exists()
        if exists and not real.is_file():
            raise SpecError(name, "<file>", "exists and is not a regular file")
        return SaveTarget(path=real, packaged=packaged, exists=exists)

    # -- names shown in the panel ---------------------------------------------------------------
    def display(self, path: Path) -> str:
        """`path` relative to the work folder when inside it, else absolute."""
        real = Path(os.path.realpath(path))
        return str(real.relative_to(self.workdir)) if _inside(real, self.workdir) and real != self.workdir else str(real)

    def suggested_name(self, source: Path | None) -> str:
        """The default Save name: the source itself when it is a user file in the work folder, else
        a new file of the same name in the work folder (never a packaged file)."""
        if source is None:
            return "untitled.seq.toml"
        real = Path(os.path.realpath(source))
        if _inside(real, self.workdir) and not self.packaged_path(real):
            return self.display(real)
        return real.name

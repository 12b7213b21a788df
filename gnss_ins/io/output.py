"""Run folders and output files: written aside and moved into place, never half-written.

Every command that writes results goes through this module: :class:`RunFolder` for a run
folder (``baseline``, ``smooth``, ``simulate``, ``demo``), :class:`StagedFiles` for single
files (``calibrate``'s ``calib.json`` and figure, ``eval``'s ``eval.json``). Both follow the
bag writer (:func:`gnss_ins.io.writer.write_bag`):

1. before anything is computed, the target is checked: a folder target must be a folder or
   missing (not a file, not ``/dev/null``), a non-empty one is refused unless
   ``overwrite`` (and then only when it holds the ``marker`` file a previous run wrote, so
   ``--overwrite`` never empties a folder of someone's own files); a file target must be a
   regular file or missing;
2. the results are written into a hidden staging folder beside the target
   (``.NAME.XXXX.partial``), created at once so an unwritable place (read-only file system,
   no permission, a path through a file) fails before the work starts;
3. only when every file is written is the staging folder renamed onto the target (a
   previous run folder is moved aside first and removed after); on any failure the staging
   folder is removed and the target is left as it was.

Operating-system failures while writing (a full disk, a read-only file system) become one
:class:`~gnss_ins.errors.OutputError` naming the target, the cause and the fix.
"""

from __future__ import annotations

import contextlib
import errno
import re
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType

from gnss_ins.errors import OutputError

_FIXES = {
    errno.ENOSPC: "no space left on the device; free some space or choose another output",
    errno.EDQUOT: "the disk quota is exceeded; free some space or choose another output",
    errno.EROFS: "the file system is read-only; choose an output on a writable disk",
    errno.EACCES: "permission denied; choose an output folder you may write to",
    errno.EPERM: "operation not permitted; choose an output folder you may write to",
    errno.ENOTDIR: "a part of the path is a file, not a folder; choose another output",
    errno.EISDIR: "a folder is in the way; choose another output",
    errno.ENAMETOOLONG: "the name is too long; choose a shorter output path",
    errno.EBUSY: "it is in use (a mount point or the current folder?); choose another output",
}


def describe_os_error(err: OSError, target: Path, action: str = "cannot write") -> str:
    """One line for an OSError met while writing ``target``: what, why, how to fix."""
    why = _FIXES.get(err.errno or 0) or f"{err.strerror or err}; check the output path"
    return f"{target}: {action} ({why}); nothing was written"


def output_error(err: OSError, target: Path, action: str = "cannot write") -> OutputError:
    """:func:`describe_os_error` as an :class:`OutputError`."""
    return OutputError(describe_os_error(err, target, action))


# mkdtemp's names: PREFIX + 8 of [a-z0-9_] + SUFFIX
_STAGED = re.compile(r"\.(?P<name>.+)\.[a-z0-9_]{8}\.partial")


def target_name(folder: Path) -> str:
    """The name ``folder`` has once in place: ``NAME`` for a staging folder
    (``.NAME.XXXX.partial``), else its own (what a file written inside may call the run)."""
    m = _STAGED.fullmatch(folder.name)
    return m.group("name") if m else folder.name


def _stage_beside(target: Path) -> Path:
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=parent))
    except OSError as err:
        raise output_error(err, target) from None


def check_folder_target(out_dir: Path, *, overwrite: bool, marker: str | None) -> None:
    """Refuse a folder target that is not a folder, or that holds anything but a previous
    run (see the module docstring)."""
    if out_dir.is_symlink() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: is a broken link; choose another output folder")
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(
            f"{out_dir}: exists and is not a folder (the output is a folder of files); "
            "choose another name"
        )
    if not out_dir.is_dir():
        return
    try:
        entries = [p.name for p in out_dir.iterdir()]
    except OSError as err:
        raise output_error(err, out_dir, "cannot list the output folder") from None
    if not entries:
        return
    if not overwrite:
        raise OutputError(
            f"{out_dir}: folder exists and is not empty; choose another or pass --overwrite"
        )
    if marker is not None and marker not in entries:
        raise OutputError(
            f"{out_dir}: --overwrite replaces a previous run folder, and this one holds no "
            f"{marker} (it is not one); choose another output folder"
        )
    here = Path.cwd().resolve()
    resolved = out_dir.resolve()
    if resolved == here or resolved in here.parents:
        raise OutputError(
            f"{out_dir}: is the current folder (or holds it) and cannot be replaced; run "
            "from elsewhere or choose another output folder"
        )


class RunFolder:
    """A run folder being written: results go into :attr:`path` (the staging folder).

    Use as a context manager; the target is checked and the staging folder made on entry
    (so do it before the long computation). Leaving the block normally moves the staging
    folder into place; an exception removes it. Wrap the writing itself in
    :meth:`writing` so operating-system errors become :class:`OutputError`.
    """

    def __init__(self, out_dir: Path, *, overwrite: bool = False, marker: str | None = None):
        self.target = Path(out_dir)
        self.overwrite = overwrite
        self.marker = marker
        self.path = Path()

    def __enter__(self) -> RunFolder:
        check_folder_target(self.target, overwrite=self.overwrite, marker=self.marker)
        self.path = _stage_beside(self.target)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        try:
            self._commit()
        except OSError as err:
            shutil.rmtree(self.path, ignore_errors=True)
            raise output_error(err, self.target) from None

    @contextlib.contextmanager
    def writing(self) -> Iterator[Path]:
        """A block that writes into the staging folder; OSError -> OutputError."""
        try:
            yield self.path
        except OSError as err:
            raise output_error(err, self.target) from None

    def _commit(self) -> None:
        target = self.target
        # Checked again: something may have appeared while we computed.
        check_folder_target(target, overwrite=self.overwrite, marker=self.marker)
        old: Path | None = None
        if target.is_dir() and any(target.iterdir()):
            old = Path(
                tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent)
            )
            target.rename(old / target.name)
        try:
            self.path.rename(target)  # replaces an empty folder atomically
        except OSError:
            if old is not None:  # put the previous run back
                (old / target.name).rename(target)
                shutil.rmtree(old, ignore_errors=True)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def check_file_target(path: Path, *, overwrite: bool, create_folder: bool = False) -> None:
    """Refuse a file target that exists (unless ``overwrite``), is not a regular file
    (a folder, ``/dev/null``), or whose folder is missing (unless ``create_folder``)."""
    if path.exists() and not path.is_file():
        raise OutputError(
            f"{path}: exists and is not a regular file; choose another name for the output"
        )
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: exists already; remove it, choose another, or pass --overwrite")
    if path.parent.exists() and not path.parent.is_dir():
        raise OutputError(f"{path.parent}: is not a folder; choose another output path")
    if not create_folder and not path.parent.is_dir():
        raise OutputError(f"{path.parent}: no such folder for the output; create it first")


class StagedFiles:
    """Files being written: each of :attr:`paths` is a stand-in in a staging folder beside
    its target; leaving the block normally moves them all into place (see the module
    docstring). Folders of targets are created when missing if ``create_folders``."""

    def __init__(
        self, targets: Sequence[Path], *, overwrite: bool = False, create_folders: bool = False
    ):
        self.targets = [Path(t) for t in targets]
        self.overwrite = overwrite
        self.create_folders = create_folders
        self.paths: list[Path] = []
        self._stages: list[Path] = []

    def __enter__(self) -> StagedFiles:
        for t in self.targets:
            check_file_target(t, overwrite=self.overwrite, create_folder=self.create_folders)
        try:
            for t in self.targets:
                stage = _stage_beside(t)
                self._stages.append(stage)
                self.paths.append(stage / t.name)
        except OutputError:
            self._cleanup()
            raise
        return self

    def _cleanup(self) -> None:
        for s in self._stages:
            shutil.rmtree(s, ignore_errors=True)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if exc_type is None:
                for tmp, target in zip(self.paths, self.targets, strict=True):
                    check_file_target(target, overwrite=self.overwrite, create_folder=True)
                    try:
                        tmp.replace(target)
                    except OSError as err:
                        raise output_error(err, target) from None
        finally:
            self._cleanup()

    @contextlib.contextmanager
    def writing(self) -> Iterator[list[Path]]:
        """A block that writes the stand-ins; OSError -> OutputError naming the targets."""
        try:
            yield self.paths
        except OSError as err:
            names = ", ".join(str(t) for t in self.targets)
            raise output_error(err, Path(names)) from None


def write_text_file(path: Path, text: str, *, overwrite: bool, create_folder: bool = False) -> Path:
    """Write one text file aside and move it into place (:class:`StagedFiles`)."""
    staged = StagedFiles([path], overwrite=overwrite, create_folders=create_folder)
    with staged, staged.writing() as tmp:
        tmp[0].write_text(text, encoding="utf-8")
    return path

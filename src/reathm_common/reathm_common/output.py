"""Writing results so that a failed write never leaves a truncated file nor destroys the
previous good one.

Every result file (JSON, PNG) is first written to a temporary file beside its target, in the
same directory (so the rename stays on one file system), flushed to disk, and only then renamed
over the target (``os.replace``, atomic on POSIX). A tool that writes several files stages them
all with :class:`StagedOutputs` and renames them together once every one is complete: a
failure on the way removes the temporaries and leaves the previous results as they were.

The output paths are checked before the work starts (:func:`check_output_file`,
:func:`check_output_directory`), so a wrong ``--out`` fails in a second, not after an hour of
computation.
"""
from __future__ import annotations

import os
import secrets
from pathlib import Path
from types import TracebackType

__all__ = ["OutputPathError", "check_output_file", "check_output_directory", "StagedOutputs",
           "atomic_write_text", "atomic_write_bytes"]


class OutputPathError(ValueError):
    """An output path cannot be written: a missing or read-only directory, or a directory
    where a file should go (or the reverse). The message names the path."""


def check_output_file(path: str | Path) -> Path:
    """``path`` as a file that can be (re)written: its directory exists and is writable, and
    ``path`` itself is not a directory. Raises :class:`OutputPathError`."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{path} is a directory, not a file to write")
    if path.name in ("", ".", ".."):
        raise OutputPathError(f"{path} does not name a file")
    parent = path.parent
    if not parent.exists():
        raise OutputPathError(f"cannot write {path}: the directory {parent} does not exist")
    if not parent.is_dir():
        raise OutputPathError(f"cannot write {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {path}: the directory {parent} is not writable")
    if path.exists() and not path.is_file():
        raise OutputPathError(f"{path} exists and is not a regular file")
    return path


def check_output_directory(path: str | Path) -> Path:
    """``path`` as a directory to write files into: an existing writable directory, or one
    that can be created (its nearest existing ancestor is a writable directory). Raises
    :class:`OutputPathError`; creates nothing."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputPathError(f"{path} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputPathError(f"the directory {path} is not writable")
        return path
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputPathError(f"cannot create {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot create {path}: {ancestor} is not writable")
    return path


def _temporary_beside(target: Path) -> Path:
    """A fresh name in the target's directory, hidden, keeping the target's suffix (so a
    plotting library still infers the format from it)."""
    return target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")


def _sync_file(path: Path) -> None:
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


class StagedOutputs:
    """Files written beside their targets and renamed into place together.

    ::

        with StagedOutputs() as outputs:
            figure.savefig(outputs.stage(png_path))        # write to the temporary path
            outputs.write_text(json_path, text)
        # here every target is complete; on an exception none was touched

    Targets are renamed in the order they were staged (stage the file other tools look for,
    e.g. the JSON, last). :meth:`commit` runs on a normal exit of the ``with`` block,
    :meth:`discard` on an exception.
    """

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []

    def stage(self, target: str | Path) -> Path:
        """A temporary path to write ``target``'s content to (created empty, mode per umask)."""
        target = Path(target)
        temporary = _temporary_beside(target)
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        os.close(descriptor)
        self._staged.append((temporary, target))
        return temporary

    def write_bytes(self, target: str | Path, data: bytes) -> None:
        with open(self.stage(target), "wb") as stream:
            stream.write(data)

    def write_text(self, target: str | Path, text: str) -> None:
        self.write_bytes(target, text.encode("utf-8"))

    @property
    def targets(self) -> list[Path]:
        return [target for _, target in self._staged]

    def commit(self) -> list[Path]:
        """Flush every temporary to disk, then rename each over its target. Returns the
        targets. A failure before the first rename removes every temporary."""
        try:
            for temporary, _ in self._staged:
                _sync_file(temporary)
        except BaseException:
            self.discard()
            raise
        done = []
        try:
            for temporary, target in self._staged:
                os.replace(temporary, target)
                done.append(target)
        finally:
            self._staged = [(temporary, target) for temporary, target in self._staged
                            if target not in done]
            self.discard()
        return done

    def discard(self) -> None:
        """Remove the temporaries not yet renamed; the targets stay as they were."""
        for temporary, _ in self._staged:
            temporary.unlink(missing_ok=True)   # a temporary never written is not an error
        self._staged = []

    def __enter__(self) -> StagedOutputs:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file beside it and a rename."""
    with StagedOutputs() as outputs:
        outputs.write_bytes(path, data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file beside it and a rename."""
    return atomic_write_bytes(path, text.encode("utf-8"))

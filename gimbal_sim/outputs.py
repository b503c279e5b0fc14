"""Output folders written all at once: a command's results appear complete, or not at all.

A command writes into a hidden temporary folder beside the target and renames
it onto the target when every file is written. A failure or an interrupt
(Ctrl-C) on the way removes the temporary folder and any parent folder it had
to create, so no half set of results (or an empty folder) is ever left behind. The
folder gets the permissions of any folder the user makes (0o777 less the
umask), not the private 0o700 of a temporary folder.

Without ``--out`` every command writes to a new folder of its own,
``runs/<command>-<date>-<time>`` (:func:`output_dir`), so a second run never
collides with the first.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from gimbal_sim.validation import SpecError

RUNS = Path("runs")
"""Where a command's results go when no ``--out`` names a folder (relative to the cwd)."""


def new_output_dir(command: str) -> Path:
    """``runs/<command>-YYYYmmdd-HHMMSS`` (``-2``, ``-3``, ... after it if taken): a new folder.

    Only the path is chosen; the folder is made when the results are written
    (:func:`atomic_output_dir`).
    """
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = RUNS / f"{command}-{stamp}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def output_dir(given: str | os.PathLike[str] | None, command: str, key: str = "--out") -> Path:
    """The folder ``command`` writes to: ``given`` if set (checked by :func:`check_output_dir`),
    else a new one from :func:`new_output_dir`. Every subcommand's default goes through here."""
    return new_output_dir(command) if given is None else check_output_dir(given, key)


def user_folder_mode() -> int:
    """0o777 less the process's umask: the mode ``mkdir`` gives a new folder."""
    umask = os.umask(0o022)  # reading the umask means setting it; put it straight back
    os.umask(umask)
    return 0o777 & ~umask


def check_output_dir(path: str | os.PathLike[str], key: str = "--out") -> Path:
    """``path`` as a Path, or a :class:`SpecError` naming ``key`` if it cannot take new results.

    Allowed: a path that does not exist yet, or an empty folder. A file, or a
    folder that already holds something, is refused: results are never
    mixed with, or silently replace, earlier ones.
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise SpecError(
            f"{key} = {str(target)!r} is an existing file; allowed: a new or empty folder"
        )
    if target.is_dir() and any(target.iterdir()):
        raise SpecError(
            f"{key} = {str(target)!r} is a folder that is not empty; allowed: a new or empty "
            "folder (remove it, or choose another)"
        )
    for parent in target.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise SpecError(
                    f"{key} = {str(target)!r}: {str(parent)!r} is a file, not a folder"
                )
            break
    return target


@contextmanager
def atomic_output_dir(path: str | os.PathLike[str], key: str = "--out") -> Iterator[Path]:
    """Yield a temporary folder that becomes ``path`` when the block ends without an error.

    Parameters
    ----------
    path : path-like
        The folder the results go to; checked by :func:`check_output_dir`.
    key : str
        The option or argument that named ``path``, for error messages.

    Raises
    ------
    SpecError
        If ``path`` is refused by :func:`check_output_dir`, or its place
        cannot be written (the temporary folder is made on entry, so an
        unwritable place fails before any work starts).
    """
    target = check_output_dir(path, key)
    parent = target.absolute().parent
    created = [p for p in reversed((parent, *parent.parents)) if not p.exists()]
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        work = Path(
            tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent)
        )
        # mkdtemp makes the folder private (0o700); the results are an ordinary folder
        os.chmod(work, user_folder_mode())
    except OSError as err:
        _remove_empty(created)
        raise SpecError(f"{key} = {str(target)!r} cannot be written: {err.strerror}") from None
    try:
        yield work
        if target.is_dir():
            target.rmdir()  # empty, as checked; a folder filled meanwhile makes this fail
        os.replace(work, target)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        _remove_empty(created)
        raise


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this module created, deepest first, as long as they are empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            return

"""Output folders written all at once: a command's results appear complete, or not at all.

A command writes into a hidden temporary folder beside the target and renames
it onto the target when every file is written. A failure or an interrupt
(Ctrl-C) on the way removes the temporary folder and any parent folder it had
to create, so no half set of results (or an empty folder) is ever left behind.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from gimbal_sim.validation import SpecError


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

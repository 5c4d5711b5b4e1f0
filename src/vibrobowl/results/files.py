"""Writing result files atomically: a temporary file beside the target, then a rename, so a
failed or interrupted write never leaves a half-written file under the target's name."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from ..errors import UserError


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success. A
    write that fails with an OS error (ENOSPC, EDQUOT, EIO …) leaves no partial file and the
    previous ``path`` untouched, and is reported as a :class:`UserError` naming the file."""
    path = Path(path)
    make_folder(path.parent, f"cannot write '{path}'")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise UserError(f"cannot write '{path}': {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a quota, a lost mount: the old file stays as it was
        if path.is_dir():
            kept = " (a folder is there; give a file's path)"
        else:
            kept = " (the file there before is unchanged)" if path.exists() else ""
        raise UserError(f"cannot write '{path}': {exc.strerror or exc}{kept}") from None
    finally:
        tmp.unlink(missing_ok=True)


def make_folder(folder: str | Path, what: str) -> bool:
    """Make ``folder`` and the folders above it; whether it was not there before. A
    :class:`UserError` starting with ``what`` if the system refuses (a folder on the way
    that is a file is named as one: the system says "File exists" of it)."""
    folder = Path(folder)
    made = not folder.is_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{what}: {not_a_folder(folder) or exc.strerror or exc}") from None
    return made


def not_a_folder(folder: str | Path) -> str | None:
    """Why ``folder`` cannot be a folder — "'X' is a file, not a folder" for it or a folder
    on the way that is a file — or None (a check before work whose output goes there)."""
    folder = Path(folder)
    file = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()), None)
    return f"'{file}' is a file, not a folder" if file else None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

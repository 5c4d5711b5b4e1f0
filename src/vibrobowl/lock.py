"""One writer per output: a run holds ``FILE.h5.lock`` beside its results file (a sweep
``DIR/.lock``) while it works, so that a second run given the same output is refused at
once instead of both writing the same checkpoint and results.

The lock is an ``flock`` on the file (released by the system when the process ends, however
it ends); the file holds the holder's process id for the message. Where ``fcntl`` is
missing (not POSIX), nothing is locked.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from .errors import UserError


@contextlib.contextmanager
def holding(lock: Path, what: str):
    """Hold an exclusive lock on file ``lock`` for the ``with`` block; a :class:`UserError`
    naming ``what`` (the output) if another process holds it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    from .results.files import make_folder

    lock = Path(lock)
    make_folder(lock.parent, f"cannot write '{what}'")
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise UserError(
                f"cannot write '{what}': its lock file '{lock}' cannot be opened "
                f"({exc.strerror or exc}); remove what is there, or give another output"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise UserError(
                f"'{what}' is being written by another run (process {holder}, holding "
                f"'{lock}'); wait for it to end, or give another output"
            ) from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder before removed the file as we opened it: take the new one
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)  # (while still held: a waiting opener sees a new file)
        os.close(fd)


def for_results(out: Path) -> Path:
    """The lock file of results file ``out``: FILE.h5 → FILE.h5.lock."""
    out = Path(out)
    return out.with_name(out.name + ".lock")

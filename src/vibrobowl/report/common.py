"""What every report figure shares: the file-only matplotlib backend, atomic PNG saving, and
a set of figures written all or none (:func:`write_all`)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")  # files only: CI and servers have no display
import matplotlib.pyplot as plt

from ..errors import UserError
from ..results import atomic_path
from ..results.files import make_folder


def save_png(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` (PNG, 130 dpi) atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path


def write_all(out: Path, make: Callable[[Path], list[Path]], option: str = "--out") -> list[Path]:
    """The files ``make(folder)`` writes into a folder of its own inside folder ``out``, moved
    into ``out`` once all are made — and only if none of their names there is a folder — so
    that a failure (a file that cannot be read, a name taken) leaves no part of the set;
    ``out`` itself is removed if this made it and nothing else is in it. ``option`` names
    ``out`` in the messages."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{option} '{out}' is a file; give a directory")
    made = make_folder(out, f"{option} '{out}': cannot make the folder")
    try:
        staging = Path(tempfile.mkdtemp(prefix=".figures-", dir=out))
    except OSError as exc:
        raise UserError(f"{option} '{out}': cannot make the folder ({exc.strerror})") from None
    try:
        written = make(staging)
        final = [out / p.relative_to(staging) for p in written]
        taken = next((p for p in final if p.is_dir()), None)
        if taken is not None:
            raise UserError(f"{option} '{out}': '{taken}' is a folder; remove it, or give another")
        for p, there in zip(written, final):
            there.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, there)
        return final
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if made and out.is_dir() and not any(out.iterdir()):
            out.rmdir()

"""A disk cache of part templates (``vibrobowl.geometry.parts.template``).

A part's template — its principal frame, sphere fill and face lookup — takes seconds to
build (the built-in phalanges: 2.5–4 s each on 2 cores), and every run, every sweep case
and every test that has parts would build the same ones again. The cache keeps each in one
``.npz`` file named by a hash of everything it is made from: the mesh's vertices and faces
(as given), the density, the fill's settings, the source of the module that builds it
(``geometry/parts.py``), so that a change to the construction is never served from an old
file, and the file's format. A file that cannot be read is built again; one that
cannot be written is not kept (the run goes on).

The files are not compressed: a phalanx's face lookup is 1.3–2 million ids, which zlib
kept in 1.4–2 MB but took 19–26 ms a part to inflate at every run's start, against 4–5 ms
to read the 5.5–8 MB plainly (a run of configs/quick.yaml loads three).

Where: ``$VIBROBOWL_CACHE`` if set (``off`` turns the cache off), else
``$XDG_CACHE_HOME/vibrobowl`` or ``~/.cache/vibrobowl``; the templates in ``parts/`` below
it. A cached template equals a built one to the bit (the arrays are stored as they are).

The folder is kept under :data:`LIMIT` bytes: every change to the builder's source names
every template anew, so the files of earlier versions (and of meshes no longer used) would
pile up. A file read is marked as used (its time set to now); after each new file, the
least recently used go until the rest fit, the new one always kept. A write that was cut
short leaves a ``.tmp`` file, removed then once it is an hour old.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np

# the code that builds a template: its source is part of every key
_BUILDER = Path(__file__).with_name("parts.py")
# and the files' format (the compressed files of before are named by keys without it)
_FORMAT = b"npz, not compressed"
# the folder's most bytes: some sixty templates of the built-in phalanges (5.5–8 MB each)
LIMIT = 512 * 2**20
# s: a temporary file older than this is a write cut short
_STALE_TMP = 3600.0


def cache_dir() -> Path | None:
    """The folder of cached templates, or None when ``$VIBROBOWL_CACHE`` is ``off``."""
    root = os.environ.get("VIBROBOWL_CACHE")
    if root is not None and root.strip().lower() == "off":
        return None
    if root:
        return Path(root) / "parts"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "vibrobowl" / "parts"


def key(vertices: np.ndarray, faces: np.ndarray, *numbers) -> str:
    """The hash naming a template built from ``vertices``, ``faces`` and ``numbers``."""
    h = hashlib.sha256(_BUILDER.read_bytes())
    h.update(_FORMAT)
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(repr(tuple(float(x) for x in numbers)).encode())
    return h.hexdigest()[:32]


def load(name: str) -> dict[str, np.ndarray] | None:
    """The arrays stored under ``name``, or None (no cache, no file, or a bad one)."""
    folder = cache_dir()
    if folder is None:
        return None
    path = folder / f"{name}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, KeyError, EOFError):
        return None
    with contextlib.suppress(OSError):  # (used now: the last to go, _prune)
        os.utime(path)
    return arrays


def store(name: str, arrays: dict[str, np.ndarray]) -> None:
    """Keep ``arrays`` under ``name``, atomically; silently not where it cannot be written."""
    folder = cache_dir()
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **arrays)
            os.replace(tmp, folder / f"{name}.npz")
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        return
    _prune(folder, keep=f"{name}.npz")


def _prune(folder: Path, keep: str) -> None:
    """The least recently used templates of ``folder`` removed until the rest are at most
    :data:`LIMIT` bytes (never ``keep``), and temporary files of writes cut short. A file
    that goes away meanwhile (another process's prune) or cannot be removed is passed by."""
    now = time.time()
    files = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return
    for path in entries:
        try:
            st = path.stat()
        except OSError:
            continue
        if path.suffix == ".tmp":
            if now - st.st_mtime > _STALE_TMP:
                with contextlib.suppress(OSError):
                    path.unlink()
        elif path.suffix == ".npz":
            files.append((st.st_mtime, st.st_size, path))
    total = sum(size for _, size, _ in files)
    for _, size, path in sorted(files, key=lambda f: f[0]):
        if total <= LIMIT:
            break
        if path.name == keep:
            continue
        try:
            path.unlink()
        except OSError:
            continue
        total -= size

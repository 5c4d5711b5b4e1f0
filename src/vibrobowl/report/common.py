"""What every report figure shares: the file-only matplotlib backend and atomic PNG saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: CI and servers have no display
import matplotlib.pyplot as plt

from ..results import atomic_path


def save_png(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` (PNG, 130 dpi) atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path

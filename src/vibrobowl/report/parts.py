"""A picture of the parts' sphere fills: each part's mesh seen from two sides (body frame:
along its long axis across) with the member spheres drawn over it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import plt, save_png


def fill_views(templates, out: Path) -> Path:
    """``parts.png`` in folder ``out``: a row per template (vibrobowl.geometry.parts
    .PartTemplate), its side and top views with the spheres."""
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Circle

    rows = max(len(templates), 1)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 1.0 + 2.4 * rows), squeeze=False)
    for row, t in zip(axes, templates):
        tri = np.asarray(t.mesh.triangles) * 1e3
        for ax, (u, v), view in ((row[0], (0, 2), "side (x–z)"), (row[1], (0, 1), "top (x–y)")):
            ax.add_collection(PolyCollection(tri[:, :, [u, v]], facecolor="0.85", edgecolor="none"))
            for c, r in zip(t.centers * 1e3, t.radii * 1e3):
                ax.add_patch(Circle((c[u], c[v]), r, fill=False, lw=0.7, color="tab:blue"))
            ax.autoscale_view()
            ax.set_aspect("equal")
            ax.set_xlabel("x (long axis), mm")
            ax.set_ylabel("mm")
            ax.set_title(
                f"{t.name}, {view}: {len(t.radii)} spheres, deviation "
                f"{t.deviation * 1e3:.2f} mm, volume ratio {t.volume_ratio:.3f}",
                fontsize=8,
            )
    fig.tight_layout()
    return save_png(fig, Path(out) / "parts.png")

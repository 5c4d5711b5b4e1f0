"""The finishing estimate's figure (``run_finishing.png``): per part, the roughness Ra each
face has after ``finishing.after_hours``, unrolled as the parts' energy maps are, and the
share of its area at the target Ra against finishing time (docs/finishing.md)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..metrics.finishing import HOUR, MICROMETRE, FinishingEstimate, area_reached
from .common import plt, save_png
from .run import unrolled_part


def finishing_figure(f, est: FinishingEstimate, out: Path) -> Path:
    """``run_finishing.png`` in folder ``out`` from the estimate ``est``
    (:func:`vibrobowl.metrics.finishing.estimate`) of the open results file ``f``."""
    from matplotlib.colors import TwoSlopeNorm

    s = est.settings
    after, target, fraction = s.after_hours, s.target_ra_um, s.area_fraction
    # green at or below the target, red above it, the target itself the midpoint
    norm = TwoSlopeNorm(vcenter=target, vmin=s.plateau_ra_um, vmax=s.initial_ra_um)
    rows = len(est.parts)
    fig, axes = plt.subplots(
        rows,
        2,
        figsize=(11.5, 1.6 + 2.4 * rows),
        squeeze=False,
        gridspec_kw={"width_ratios": [2.3, 1]},
    )
    for (left, right), part in zip(axes, est.parts):
        g = f[f"parts/{part.index}"]
        ra_um = part.roughness_after / MICROMETRE
        image, span = unrolled_part(g["vertices"][()], g["faces"][()], ra_um * part.areas)
        shown = left.imshow(
            np.ma.masked_invalid(image.T),
            origin="lower",
            aspect="auto",
            cmap="RdYlGn_r",
            norm=norm,
            extent=(*span, -180, 180),
        )
        bar = fig.colorbar(shown, ax=left, label=f"Ra after {after:g} h, µm")
        bar.ax.axhline(target, color="k", lw=1.2)
        left.set_ylabel("around, deg")
        mean_ra = float(np.sum(ra_um * part.areas) / np.sum(part.areas))
        left.set_title(
            f"part {part.index}: {part.name} — after {after:g} h: mean Ra {mean_ra:.2f} µm, "
            f"{part.reached_after:.0%} of the area at ≤ {target:g} µm",
            fontsize=9,
        )
        _area_curve(right, part, after, fraction)
    axes[-1, 0].set_xlabel("along the part's long axis, mm")
    axes[-1, 1].set_xlabel("finishing time, h")
    cal = est.calibration
    ref = (
        f"part {s.coupon.reference_part}'s mean"
        if s.coupon.reference_part is not None
        else "the coupon's"
    )
    fig.suptitle(
        f"Finishing estimate: Ra {s.initial_ra_um:g} → plateau {s.plateau_ra_um:g} µm; coupon "
        f"{s.coupon.ra_um:g} µm after {s.coupon.hours:g} h at {cal.reference_power:.3g} W/m² "
        f"({ref}), τ_ref = {cal.time_constant / HOUR:.3g} h; removal ∝ shear power",
        fontsize=9,
    )
    fig.tight_layout()
    return save_png(fig, Path(out) / "run_finishing.png")


def _area_curve(ax, part, after: float, fraction: float) -> None:
    """The share of the part's area at the target against time (h), with the time at which
    ``fraction`` of it is there."""
    times = part.time_to_target / HOUR
    finite = times[np.isfinite(times)]
    done = part.target_time / HOUR
    # past the target time and after_hours both (a part never finished: 2.5 × after_hours)
    end = 1.25 * max(after, done) if math.isfinite(done) else 2.5 * after
    grid = np.concatenate([[0.0], np.sort(finite[finite <= end]), [end]])
    ax.step(grid, area_reached(times, part.areas, grid), where="post", color="tab:blue")
    ax.axhline(fraction, color="0.4", ls="--", lw=0.9, label=f"{fraction:.0%} of the area")
    ax.axvline(after, color="0.5", ls=":", lw=1.0, label=f"{after:g} h (the map)")
    if math.isfinite(done):
        ax.plot([done], [fraction], "o", color="tab:green")
        label = f"{fraction:.0%} of the area at target after {done:.3g} h"
    else:
        never = 1.0 - float(area_reached(times, part.areas, math.inf))
        label = f"never {fraction:.0%}: {never:.0%} of the area has no shear"
    ax.set_title(label, fontsize=9)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(0.0, end)
    ax.set_ylabel("area at target")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)

"""Finishing exposure: the maps by mechanism, their uniformity, and its error bars.

The DEM books each contact's works where it happens (``vibrobowl.kernels.maps``): per face
of the bowl and of every part, seven slots (``MAP_*``). Here they become the named maps of
the results file (:data:`MECHANISMS`, J per face over the window, the count a count) and
the figures a finishing engineer reads:

- the parts' **shear power** (Coulomb slip work per area and time, W/m²) — the finishing
  proxy: vibratory finishing removes material mostly by sliding;
- its uniformity: area-weighted CoV, the 5th and 95th percentiles, and the **under-exposed
  area fraction** (the share of the area worked at less than half the part's mean rate),
  per part and over all parts (each part's faces at their own rate, all areas weighed);
- the bowl's maps are liner wear: their uniformity is taken over the **wetted** faces (any
  contact in the window), whose area is reported beside it.

Error bars: the window is cut into blocks (``simulation.blocks``); a figure's standard
error is the block jackknife's (:func:`vibrobowl.metrics.blocks.jackknife`): the figure
recomputed from the window less each block in turn. For a figure linear in the maps (the
mean power) that is the batch-means error exactly; for the CoV and the percentiles, which
fall as the exposure grows, the leave-one-out windows keep nearly the full exposure, where
the blocks' own values would each show a fifth of it.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels.maps import (
    MAP_ARCHARD,
    MAP_IMPACT_COUNT,
    MAP_IMPACT_ENERGY,
    MAP_NORMAL,
    MAP_ROLLING,
    MAP_SHEAR,
    SPECTRUM_BINS,
    SPECTRUM_LOW,
    SPECTRUM_PER_DECADE,
)
from . import blocks
from .energy_maps import uniformity

MECHANISMS = ("shear_work", "archard_work", "impact_energy", "impact_count", "dissipated")
# a face is under-exposed below this fraction of its part's mean shear power
UNDEREXPOSED = 0.5


def named(entries: np.ndarray) -> dict[str, np.ndarray]:
    """The maps by mechanism (:data:`MECHANISMS`, each (F,)) from map entries (F, N_MAP)."""
    e = np.asarray(entries, dtype=float)
    return {
        "shear_work": e[:, MAP_SHEAR],
        "archard_work": e[:, MAP_ARCHARD],
        "impact_energy": e[:, MAP_IMPACT_ENERGY],
        "impact_count": e[:, MAP_IMPACT_COUNT],
        "dissipated": e[:, MAP_NORMAL : MAP_ROLLING + 1].sum(axis=1),
    }


def spectrum_edges() -> np.ndarray:
    """The impact spectrum's bin edges, J (SPECTRUM_BINS + 1; the first bin also holds the
    impacts below its lower edge, the last those above its upper one)."""
    return SPECTRUM_LOW * 10.0 ** (np.arange(SPECTRUM_BINS + 1) / SPECTRUM_PER_DECADE)


def exposure_stats(work: np.ndarray, areas: np.ndarray, seconds: float) -> dict[str, float]:
    """Area-weighted statistics of the power per area work/(area·seconds) (W/m²) over
    faces: ``mean``, ``cov``, ``p5``, ``p95``, ``underexposed`` (the area fraction below
    :data:`UNDEREXPOSED` of the mean). NaN throughout where no work was booked."""
    work = np.asarray(work, dtype=float)
    if not work.sum() > 0 or not seconds > 0:
        return dict.fromkeys(("mean", "cov", "p5", "p95", "underexposed"), math.nan)
    a = np.asarray(areas, dtype=float)
    out = uniformity(work / seconds, a)
    power = work / seconds / a
    out["underexposed"] = float(a[power < UNDEREXPOSED * out["mean"]].sum() / a.sum())
    return out


def part_slices(model) -> list[slice]:
    """Each clump's rows in the parts' map entries."""
    return [slice(int(f), int(f + n)) for f, n in model.clump_faces_np]


def block_part_covs(model, marks: np.ndarray) -> np.ndarray:
    """The shear CoV over all parts in each block between consecutive ``marks`` (k, part
    faces, N_MAP) (NaN for a block without shear work)."""
    areas = part_areas(model)
    out = []
    for a, b in zip(marks[:-1], marks[1:]):
        out.append(exposure_stats(b[:, MAP_SHEAR] - a[:, MAP_SHEAR], areas, 1.0)["cov"])
    return np.asarray(out)


def part_areas(model) -> np.ndarray:
    """The area of every clump's faces, back to back as in the map entries (m²)."""
    parts = model.parts
    return np.concatenate(
        [np.asarray(parts.templates[k].mesh.area_faces) for k in parts.group] or [np.zeros(0)]
    )


def with_errors(work_marks: np.ndarray, times: np.ndarray, statistics) -> tuple[dict, dict]:
    """(``statistics(work, seconds)`` over the window, its block jackknife standard errors):
    ``statistics`` maps a work per face (F,) and its span (s) to a dict of figures; the
    window is the work between the first and the last of the marks (k, F) at ``times``
    (k,), each leave-one-out value the window less one block. An error is NaN with fewer
    than two blocks or a leave-one-out value that is not finite."""
    marks = np.asarray(work_marks, dtype=float)
    t = np.asarray(times, dtype=float)
    total, seconds = marks[-1] - marks[0], float(t[-1] - t[0])
    value = statistics(total, seconds)
    block, spans = np.diff(marks, axis=0), np.diff(t)
    leave_out = [statistics(total - block[b], seconds - spans[b]) for b in range(len(block))]
    errors = {}
    for key in value:
        loo = np.array([s[key] for s in leave_out])
        good = len(loo) > 1 and np.all(np.isfinite(loo))
        errors[key] = blocks.jackknife(loo) if good else math.nan
    return value, errors


def underexposed_fraction(work, areas, slices, seconds: float) -> float:
    """The area fraction of all parts (faces back to back, each part's rows ``slices``)
    worked below :data:`UNDEREXPOSED` of its own part's mean shear power; NaN when a part
    took no shear work."""
    under = 0.0
    for sl in slices:
        part = exposure_stats(work[sl], areas[sl], seconds)["underexposed"]
        if not math.isfinite(part):
            return math.nan
        under += part * areas[sl].sum()
    return under / float(np.sum(areas))


def part_figures(model, marks: np.ndarray, times: np.ndarray) -> tuple[dict, dict]:
    """The parts' shear figures over the window — the power, its CoV, P5/P95 over all
    their faces together, the under-exposed fraction against each part's own mean — and
    their jackknife standard errors, from the parts' map entries at each mark (k, part
    faces, N_MAP) at ``times`` (k,)."""
    areas, slices = part_areas(model), part_slices(model)

    def figures(work, seconds):
        out = exposure_stats(work, areas, seconds)
        out["underexposed"] = underexposed_fraction(work, areas, slices, seconds)
        return out

    return with_errors(marks[:, :, MAP_SHEAR], times, figures)


def block_rates(times, angles, edges) -> np.ndarray:
    """The rate (least-squares slope, per s) of ``angles`` sampled at ``times`` within each
    block between consecutive ``edges`` (s; samples on an edge count in both blocks)."""
    t = np.asarray(times, dtype=float)
    y = np.asarray(angles, dtype=float)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        pick = (t >= lo - 1e-9) & (t <= hi + 1e-9)
        out.append(blocks.block_slopes(t[pick], y[pick], 1)[0])
    return np.asarray(out)

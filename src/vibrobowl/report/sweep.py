"""Figures of a ``vibrobowl sweep`` folder: circulation against the first axis (the spread
over seeds, the sign changes marked), the parts' finishing uniformity against it (their
shear power's CoV and under-exposed area, with the bowl's wear beside), and throughput.

Rows come from ``DIR/summary.csv``; cases not done are left out (and counted in titles).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..config import read_yaml
from ..errors import UserError
from ..summary import RunSummary
from .common import plt, save_png


def load_rows(folder: Path) -> tuple[dict, list[dict]]:
    """(the resolved sweep, the summary.csv rows with numbers parsed)."""
    spec_file, table = folder / "sweep.yaml", folder / "summary.csv"
    if not spec_file.is_file() or not table.is_file():
        raise UserError(
            f"'{folder}' is not a vibrobowl sweep folder (no sweep.yaml and "
            f"summary.csv); `vibrobowl sweep` writes one"
        )
    spec = read_yaml(spec_file, "sweep's saved file")  # as the sweep file was read
    if not isinstance(spec, dict) or not isinstance(spec.get("axes"), dict):
        raise UserError(
            f"'{spec_file}' is not a resolved sweep (no axes); `vibrobowl sweep` writes one"
        )
    rows = []
    with open(table, newline="") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or ()
        missing = [k for k in ("case", "status", *spec["axes"]) if k not in header]
        if missing:
            raise _damaged(table, f"its header lacks {', '.join(missing)}")
        for row in reader:
            for key in _NUMBERS.intersection(row):
                if not _finite_or_empty(row[key]):
                    raise _damaged(
                        table,
                        f"line {reader.line_num}: {key} = {row[key]!r} is not a finite number "
                        "(the sweep writes numbers or nothing there)",
                    )
            rows.append({k: _number(v) for k, v in row.items()})
    return spec, rows


# the columns of summary.csv that hold a number or nothing: the run summaries' (JSON, which
# holds no NaN or infinity), less its flag and path, and each case's repeat and seed
_NUMBERS = (set(RunSummary.flat({})) - {"steady", "output"}) | {"repeat", "seed"}


def _damaged(table: Path, what: str) -> UserError:
    return UserError(
        f"'{table}' is damaged: {what}; `vibrobowl sweep SWEEP.yaml --out DIR --resume` "
        "writes it again from the cases' folders"
    )


def _finite_or_empty(text) -> bool:
    if text == "":
        return True
    try:
        return math.isfinite(float(text))
    except (TypeError, ValueError):  # (None: a row shorter than the header)
        return False


def _number(text: str):
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def report(folder: Path, out: Path) -> list[Path]:
    folder = Path(folder)
    spec, rows = load_rows(folder)
    axes = list(spec["axes"])
    done = [r for r in rows if r["status"] == "done"]
    if not done:
        raise UserError(f"'{folder}': no case is done yet; nothing to draw")
    figures = [
        circulation(spec, done, len(rows), axes, out),
        uniformity(spec, done, len(rows), axes, out),
        throughput(done, len(rows), out),
    ]
    if any(r.get("bowl_amplitude_mm.x") is not None for r in done):
        figures.append(machine(done, len(rows), axes, out))
    return figures


def _series(rows, axes, key):
    """Per combination of the other axes: (label, x values, per-x list of values of key)."""
    first, others = axes[0], axes[1:]
    groups: dict = {}
    for r in rows:
        if r.get(key) is None or not isinstance(r[first], float):
            continue
        label = ", ".join(
            f"{k.split('.')[-1]} = {r[k]:g}"
            if isinstance(r[k], float)
            else f"{k.split('.')[-1]} = {r[k]}"
            for k in others
        )
        groups.setdefault(label, {}).setdefault(r[first], []).append(r[key])
    out = []
    for label, by_x in groups.items():
        xs = np.array(sorted(by_x))
        out.append((label, xs, [by_x[x] for x in xs]))
    return out


def sign_changes(xs: np.ndarray, means: np.ndarray) -> list[float]:
    """Where a piecewise-linear curve through (xs, means) crosses zero."""
    out = []
    for k in range(len(xs) - 1):
        a, b = means[k], means[k + 1]
        if a == 0.0:
            out.append(float(xs[k]))
        elif a * b < 0:
            out.append(float(xs[k] + (xs[k + 1] - xs[k]) * a / (a - b)))
    if len(means) and means[-1] == 0.0:
        out.append(float(xs[-1]))
    return out


def _draw(ax, series, marker="o"):
    for label, xs, values in series:
        means = np.array([np.mean(v) for v in values])
        lo = np.array([np.min(v) for v in values])
        hi = np.array([np.max(v) for v in values])
        (line,) = ax.plot(xs, means, marker=marker, lw=1.2, label=label or None)
        if any(len(v) > 1 for v in values):
            ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2)
            for x, v in zip(xs, values):
                ax.plot([x] * len(v), v, ".", color=line.get_color(), ms=3)
        yield line, xs, means


def circulation(spec, rows, total, axes, out) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for line, xs, means in _draw(ax, _series(rows, axes, "circulation_rate_rad_s")):
        for z in sign_changes(xs, means):
            ax.axvline(z, color=line.get_color(), ls=":", lw=1.0)
            ax.annotate(
                f"sign change ≈ {z:.0f}",
                (z, 0),
                textcoords="offset points",
                xytext=(4, 8),
                fontsize=8,
                color=line.get_color(),
            )
    parts = _series(rows, axes, "part_circulation_rate_rad_s")
    for label, xs, values in parts:
        ax.plot(
            xs,
            [np.mean(v) for v in values],
            "s--",
            lw=0.9,
            ms=4,
            label=f"parts{', ' + label if label else ''}",
        )
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel(axes[0])
    ax.set_ylabel("circulation rate, rad/s\n(+ = counter-clockwise from above)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    repeats = spec.get("repeats", 1)
    ax.set_title(
        f"Media circulation against {axes[0]} ({len(rows)} of {total} cases"
        + (f"; band: min–max over {repeats} seeds" if repeats > 1 else "")
        + ")",
        fontsize=10,
    )
    fig.tight_layout()
    return save_png(fig, Path(out) / "sweep_circulation.png")


def uniformity(spec, rows, total, axes, out) -> Path:
    """The parts' finishing uniformity against the first axis: the CoV of their shear
    power and their under-exposed area (error bars: each case's block standard error), and
    their mean shear power; the bowl's wear CoV over its wetted faces, dashed, beside."""
    panels = (
        ("part_shear_cov", "parts' shear-power CoV\n(lower = more uniform)"),
        ("part_underexposed_fraction", "under-exposed area\n(< ½ the part's mean)"),
        ("part_shear_power_W_m2", "parts' shear power,\nW/m²"),
    )
    fig, grid = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), sharex=True)
    for ax, (key, label) in zip(grid, panels):
        errors = {lb: (x, e) for lb, x, e in _series(rows, axes, f"{key}_stderr")}
        for (lb, *_), (line, xs, means) in zip(
            _series(rows, axes, key), _draw(ax, _series(rows, axes, key), marker="s")
        ):
            if lb in errors:  # (a case's error bar: its block standard error)
                err_xs, err = errors[lb]
                ax.errorbar(
                    err_xs,
                    np.interp(err_xs, xs, means),
                    yerr=[np.mean(e) for e in err],
                    fmt="none",
                    ecolor=line.get_color(),
                    capsize=3,
                    lw=0.9,
                )
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    wear = [
        (f"bowl wear{', ' + lb if lb else ''}", x, v)
        for lb, x, v in _series(rows, axes, "wall_shear_cov")
    ]
    for line, _, _ in _draw(grid[0], wear, marker="o"):
        line.set_linestyle("--")
    grid[-1].set_xlabel(axes[0])
    if grid[0].get_legend_handles_labels()[0]:
        grid[0].legend(fontsize=7, ncol=2)
    grid[0].set_title(
        f"Finishing uniformity against {axes[0]} ({len(rows)} of {total} cases; "
        "bars: block standard errors)",
        fontsize=10,
    )
    fig.tight_layout()
    return save_png(fig, Path(out) / "sweep_uniformity.png")


def throughput(rows, total, out) -> Path:
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ids = [str(r["case"]) for r in rows]
    rate = [(r["particle_steps_per_s"] or math.nan) / 1e6 for r in rows]
    ax.bar(range(len(rows)), rate, color="tab:blue")
    ax.set_xticks(range(len(rows)), ids, rotation=60, fontsize=7, ha="right")
    ax.set_ylabel("M particle-steps/s\n(vibration phase)")
    wall = sum(r["wall_time_s"] or 0.0 for r in rows)
    ax.set_title(
        f"Throughput per case ({len(rows)} of {total} cases, {wall:.0f} s of runs)", fontsize=10
    )
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return save_png(fig, Path(out) / "sweep_throughput.png")


def machine(rows, total, axes, out) -> Path:
    """The machine under load against the first axis (a fill level, say): the bowl's
    amplitude, its tilt, the circulation rate and the drive's power, one line a
    combination of the other axes (γ, the motion's mode …)."""
    panels = (
        ("bowl_amplitude_mm.x", "bowl x amplitude, mm"),
        ("bowl_amplitude_mm.z", "bowl z amplitude, mm"),
        ("tilt_amplitude_rad.phi", "tilt φ amplitude, rad"),
        ("circulation_rate_rad_s", "circulation, rad/s"),
        ("drive_power_W", "drive power, W"),
    )
    fig, grid = plt.subplots(len(panels), 1, figsize=(8, 2.3 * len(panels)), sharex=True)
    for ax, (key, label) in zip(grid, panels):
        list(_draw(ax, _series(rows, axes, key)))
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    grid[3].axhline(0.0, color="0.5", lw=0.8)
    grid[-1].set_xlabel(axes[0])
    if grid[0].get_legend_handles_labels()[0]:
        grid[0].legend(fontsize=7, ncol=2)
    grid[0].set_title(f"The machine against {axes[0]} ({len(rows)} of {total} cases)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, Path(out) / "sweep_machine.png")

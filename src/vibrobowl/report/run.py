"""Figures of a ``vibrobowl run`` results file: circulation, the unrolled torus energy map,
the parts' energy maps, top and side views of the media (and parts) at the end, the bowl's
motion (loaded beside unloaded) and, when the run's config has ``finishing``, the parts'
finishing estimate (:mod:`vibrobowl.report.finishing`).

Every writer takes the open HDF5 file and an output folder and returns the path it wrote.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
from matplotlib.colors import LogNorm

from ..config import parse_yaml
from ..errors import UserError
from ..metrics.energy_maps import face_areas
from ..metrics.exposure import exposure_stats
from .common import plt, save_png, write_all

# what reading a damaged results file (or a sweep's summary) raises past the checks below:
# h5py's read errors (OSError, and RuntimeError for a damaged link table), missing or
# malformed attributes and columns, undecodable bytes
DAMAGED = (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError)


def report(path: Path, out: Path) -> list[Path]:
    """All figures of the results file (or sweep folder) ``path`` into folder ``out``, all or
    none (:func:`~.common.write_all`): a file that cannot be read leaves no part of a report
    (a UserError names it)."""
    path = Path(path)

    def make(folder: Path) -> list[Path]:
        try:
            return _figures(path, folder)
        except DAMAGED as exc:
            raise UserError(
                f"'{path}' cannot be read as vibrobowl results ({type(exc).__name__}: {exc}); "
                "the file may be damaged"
            ) from None

    return write_all(out, make)


def _figures(path: Path, out: Path) -> list[Path]:
    """:func:`report`'s figures, written into ``out``."""
    if path.is_dir():
        from .sweep import report as sweep_report

        return sweep_report(path, out)
    if not path.is_file():
        raise UserError(f"'{path}': no such results file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"'{path}': not an HDF5 file ({exc})") from None
    with f:
        missing = [k for k in ("metrics/time", "maps/torus_energy", "media/position") if k not in f]
        if missing or "summary" not in f.attrs:
            raise UserError(
                f"'{path}' is not a vibrobowl run results file (no "
                f"{', '.join(missing) or 'summary'}); `vibrobowl run` writes one"
            )
        scenario = parse_yaml(f.attrs["config"])  # (written by Scenario.to_yaml)
        summary = json.loads(f.attrs["summary"])
        figures = [
            circulation(f, summary, scenario, out),
            torus_energy(f, scenario, out),
            media_views(f, scenario, out),
        ]
        if "maps/profile_energy" in f:
            figures.append(profile_energy(f, out))
        if "metrics/dissipation_rate" in f:
            figures.append(energy_rate(f, scenario, out))
        if "parts" in f and len(f["parts"]):
            figures.append(part_energy(f, out))
        if "machine/time" in f and len(f["machine/time"]) > 1:
            figures.append(machine_motion(f, summary, scenario, out))
        if scenario.get("finishing") is not None:
            from ..metrics.finishing import estimate
            from .finishing import finishing_figure

            figures.append(finishing_figure(f, estimate(f), out))
        return figures


def machine_motion(f, summary: dict, scenario: dict, out: Path) -> Path:
    """The bowl's motion as the run had it (loaded, in coupled mode) beside the unloaded
    one, the shaft's speed and the charge's force on the bowl, against time."""
    g = f["machine"]
    t = g["time"][()]
    pose, unloaded = g["pose"][()], g["unloaded_pose"][()]
    coupled = g.attrs.get("mode") == "coupled"
    start = scenario["simulation"]["measure_from"]
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    for ax, j, label, scale in (
        (axes[0], 0, "x, mm", 1e3),
        (axes[1], 2, "z, mm", 1e3),
        (axes[2], 3, "φ, mrad", 1e3),
    ):
        ax.plot(t, scale * unloaded[:, j], lw=0.8, color="0.55", label="unloaded")
        if coupled:
            ax.plot(t, scale * pose[:, j], lw=0.9, color="tab:red", label="loaded (coupled)")
        ax.set_ylabel(label)
    axes[3].plot(t, g["shaft_speed"][()], lw=0.9, color="tab:purple")
    axes[3].set_ylabel("shaft, rad/s")
    axes[4].plot(t, g["wall_force"][()][:, 2], lw=0.7, color="tab:brown", label="F_z")
    axes[4].axhline(-summary["charge_mass_kg"] * 9.81, color="0.4", ls=":", lw=1.0)
    axes[4].set_ylabel("charge on bowl\nF_z, N")
    axes[4].set_xlabel("t since the vibration started, s")
    for ax in axes:
        ax.axvspan(start, t[-1], color="0.9", zorder=0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    amp = summary.get("bowl_amplitude_mm") or {}
    title = (
        f"Bowl motion, {'coupled' if coupled else g.attrs.get('mode', '')} — charge "
        f"{summary['charge_mass_kg']:.2f} kg"
    )
    if amp:
        title += f"; first harmonic over the window: x {amp['x']:.3f}, z {amp['z']:.3f} mm"
    axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    return save_png(fig, Path(out) / "run_machine.png")


def circulation(f, summary: dict, scenario: dict, out: Path) -> Path:
    """Mean unwrapped toroidal and poloidal angle against time, with the fitted rates."""
    t = f["metrics/time"][()]
    start = scenario["simulation"]["measure_from"]
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for ax, name, key, label in (
        (axes[0], "toroidal_angle", "circulation_rate_rad_s", "toroidal ϑ, rad"),
        (axes[1], "poloidal_angle", "poloidal_rate_rad_s", "poloidal β, rad"),
    ):
        angle = f[f"metrics/{name}"][()]
        ax.plot(t, angle - angle[0], lw=1.0, label="media, mean")
        if name == "toroidal_angle" and "parts" in f:
            for k in sorted(f["parts"], key=int):
                g = f[f"parts/{k}"]
                traj = g["trajectory"][()]
                if len(traj):
                    phi = np.unwrap(np.arctan2(traj[:, 1], traj[:, 0]))
                    ax.plot(
                        g["time"][()],
                        phi - phi[0],
                        lw=0.8,
                        alpha=0.7,
                        label=f"part {k} ({g.attrs['name']})",
                    )
        rate = summary[key]
        pick = t >= start
        if pick.any():
            mid = np.mean(angle[pick] - angle[0]) - rate * np.mean(t[pick])
            ax.plot(
                t[pick],
                mid + rate * t[pick],
                "--",
                lw=1.0,
                label=f"fit from {start:g} s: {rate:+.3f} rad/s",
            )
        ax.axvline(start, color="0.6", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].set_xlabel("time since the vibration started, s")
    gamma = scenario["machine"]["unbalance"]["separation_deg"]
    title = (
        f"Circulation, γ = {gamma:g}° (+ = counter-clockwise from above): "
        f"{summary['circulation_speed_mm_s']:+.1f} mm/s at R_t"
    )
    if "metrics/laps_per_minute" in f:
        title += f", {float(f['metrics/laps_per_minute'][()]):+.2f} laps/min"
    if "metrics/part_laps_per_minute" in f:
        title += f"\nparts {float(f['metrics/part_laps_per_minute'][()]):+.2f} laps/min"
    if "metrics/spiral_pitch" in f and math.isfinite(float(f["metrics/spiral_pitch"][()])):
        title += f"; spiral pitch {1e3 * float(f['metrics/spiral_pitch'][()]):.0f} mm"
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    return save_png(fig, out / "circulation.png")


def energy_rate(f, scenario: dict, out: Path) -> Path:
    """The power the moving wall puts in and the rate at which the contacts dissipate it, by
    component, against time (W): how hard the bed is worked, and when it is steady."""
    t = f["metrics/time"][()]
    rate = f["metrics/dissipation_rate"][()]
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    ax.plot(t, f["metrics/wall_power"][()], color="k", lw=1.2, label="wall power in")
    for k, name in enumerate(("normal (impact)", "tangential (shear)", "rolling")):
        ax.plot(t, rate[:, k], lw=1.0, label=f"dissipated, {name}")
    ax.axvline(scenario["simulation"]["measure_from"], color="0.6", lw=0.8)
    ax.set_xlabel("time since the vibration started, s")
    ax.set_ylabel("W")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Energy rates of the vibration (all contacts)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, out / "energy_rate.png")


def torus_energy(f, scenario: dict, out: Path) -> Path:
    """The bowl's energy density (J/m²) unrolled: toroidal angle across, poloidal up."""
    density = f["maps/torus_energy"][()]
    fig, ax = plt.subplots(figsize=(9, 3.8))
    shown = np.ma.masked_invalid(density.T)
    image = ax.imshow(
        shown, origin="lower", aspect="auto", cmap="magma", extent=(-180, 180, -180, 180)
    )
    ax.set_xlabel("toroidal angle ϑ, deg")
    ax.set_ylabel("poloidal angle β, deg\n(−90 = bottom, 0 = outer wall)")
    fig.colorbar(image, ax=ax, label="dissipated energy, J/m²")
    ax.set_title("Energy dissipated on the bowl over the measuring window", fontsize=10)
    fig.tight_layout()
    return save_png(fig, out / "torus_energy.png")


def profile_energy(f, out: Path) -> Path:
    """The bowl's energy density (J/m²) over toroidal angle × distance along the channel's
    cross-section (any bowl: the half torus, a flat floor, a dome), beside the cross-section
    coloured by the density averaged around the bowl."""
    density = f["maps/profile_energy"][()]
    attrs = f["maps/profile_energy"].attrs
    edges = f["maps/profile_edges"][()] * 1e3
    line = f["maps/profile_line"][()] * 1e3
    fig, (ax, side) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [2.2, 1]})
    shown = np.ma.masked_invalid(density.T)
    image = ax.imshow(
        shown,
        origin="lower",
        aspect="auto",
        cmap="magma",
        extent=(-180, 180, edges[0], edges[-1]),
    )
    floor = 1e3 * float(attrs["floor_arc"])
    ax.axhline(floor, color="w", ls=":", lw=0.9)
    ax.text(-178, floor, " floor's lowest line", color="w", fontsize=7, va="bottom")
    ax.set_xlabel("toroidal angle ϑ, deg")
    ax.set_ylabel("along the cross-section, mm\n(0 = inner rim top or axis)")
    fig.colorbar(image, ax=ax, label="dissipated energy, J/m²")
    ax.set_title("Energy dissipated on the bowl over the measuring window", fontsize=10)
    # the cross-section, coloured by the density averaged over ϑ in each bin along it
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(np.where(np.isfinite(density), density, np.nan), axis=0)
    step = np.linalg.norm(np.diff(line, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    mid = 0.5 * (s[:-1] + s[1:])
    k = np.clip(np.searchsorted(edges, mid, side="right") - 1, 0, len(mean) - 1)
    from matplotlib.collections import LineCollection

    segments = np.stack([line[:-1], line[1:]], axis=1)
    lc = LineCollection(segments, cmap="magma", linewidths=4)
    lc.set_array(np.nan_to_num(mean[k]))
    side.add_collection(lc)
    side.plot(line[:, 0], line[:, 1], color="0.5", lw=0.5)
    side.axhline(1e3 * float(attrs["top"]), color="0.6", ls="--", lw=0.8)
    side.plot(
        [1e3 * float(attrs["mean_radius"])],
        [1e3 * float(attrs["center_height"])],
        "+",
        color="tab:blue",
        ms=10,
        label="centre circle (R, z_c)",
    )
    side.autoscale()
    side.set_aspect("equal")
    side.set_xlabel("ρ, mm")
    side.set_ylabel("z, mm")
    side.legend(fontsize=7, loc="upper left")
    side.set_title("the cross-section, mean over ϑ", fontsize=10)
    fig.colorbar(lc, ax=side, label="J/m²", shrink=0.8)
    fig.tight_layout()
    return save_png(fig, Path(out) / "profile_energy.png")


def _part_positions(f) -> np.ndarray:
    """The parts' last centres of mass (k, 3), m."""
    if "parts" not in f:
        return np.zeros((0, 3))
    last = [
        f[f"parts/{k}/trajectory"][-1, :3]
        for k in sorted(f["parts"], key=int)
        if len(f[f"parts/{k}/trajectory"])
    ]
    return np.array(last).reshape(-1, 3)


def media_views(f, scenario: dict, out: Path) -> Path:
    """The media at the end of the run seen from above and in the channel's cross-section."""
    x = f["media/position"][()]
    v = f["media/velocity"][()]
    bowl = scenario["bowl"]
    rt, a, zc, h = (bowl[k] for k in ("mean_radius", "tube_radius", "center_height", "rim_height"))
    line = None
    if "maps/profile_line" in f:  # (the channel as the run had it: a bowl.mesh's own)
        attrs = f["maps/profile_energy"].attrs
        rt, zc = float(attrs["mean_radius"]), float(attrs["center_height"])
        line = f["maps/profile_line"][()]
    speed = np.linalg.norm(v, axis=1) * 1e3
    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1.2, 1]})
    sc = top.scatter(x[:, 0] * 1e3, x[:, 1] * 1e3, s=2, c=speed, cmap="viridis")
    parts = _part_positions(f)
    if len(parts):
        top.scatter(
            parts[:, 0] * 1e3,
            parts[:, 1] * 1e3,
            s=40,
            marker="D",
            color="tab:red",
            edgecolor="k",
            label="parts (centre of mass)",
        )
        top.legend(fontsize=8, loc="upper right")
    ring = np.linspace(0, 2 * math.pi, 200)
    rims = (rt - a, rt + a) if line is None else (line[0, 0], line[-1, 0])
    for r in rims:
        top.plot(r * 1e3 * np.cos(ring), r * 1e3 * np.sin(ring), color="0.4", lw=0.8)
    top.set_aspect("equal")
    top.set_xlabel("x, mm")
    top.set_ylabel("y, mm")
    top.set_title("from above", fontsize=10)
    rho = np.hypot(x[:, 0], x[:, 1])
    side.scatter((rho - rt) * 1e3, (x[:, 2] - zc) * 1e3, s=2, c=speed, cmap="viridis")
    if len(parts):
        side.scatter(
            (np.hypot(parts[:, 0], parts[:, 1]) - rt) * 1e3,
            (parts[:, 2] - zc) * 1e3,
            s=40,
            marker="D",
            color="tab:red",
            edgecolor="k",
        )
    beta = np.linspace(math.pi, 2 * math.pi, 100)
    outline = (
        np.concatenate([[[-a, h]], np.stack([a * np.cos(beta), a * np.sin(beta)], 1), [[a, h]]])
        * 1e3
        if line is None
        else (line - [rt, zc]) * 1e3
    )
    side.plot(outline[:, 0], outline[:, 1], color="0.4", lw=1.0)
    side.set_aspect("equal")
    side.set_xlabel("ρ − R_t, mm")
    side.set_ylabel("z − z_c, mm")
    side.set_title("all grains in the channel's cross-section", fontsize=10)
    fig.colorbar(sc, ax=[top, side], label="speed, mm/s", shrink=0.8)
    return save_png(fig, out / "media_views.png")


# Bins of the parts' unrolled maps: along the long axis × around it.
_PART_BINS = (36, 24)


def unrolled_part(vertices: np.ndarray, faces: np.ndarray, amount: np.ndarray):
    """A part's per-face ``amount`` (F,) unrolled into bins along its long axis (body x, mm)
    × around it (the angle from body y towards z, deg), each bin's Σ amount / Σ face area
    (NaN where no face falls): an energy (J) gives J/m², Ra × area gives the bin's
    area-weighted mean Ra. Returns (the bins (along, around), the span along, mm)."""
    centre = vertices[faces].mean(axis=1)
    area = face_areas(vertices, faces)
    along = centre[:, 0] * 1e3
    around = np.degrees(np.arctan2(centre[:, 2], centre[:, 1]))
    span = (along.min(), along.max() + 1e-9)
    bins = (np.linspace(*span, _PART_BINS[0] + 1), np.linspace(-180, 180, _PART_BINS[1] + 1))
    e_sum, _, _ = np.histogram2d(along, around, bins, weights=amount)
    a_sum, _, _ = np.histogram2d(along, around, bins, weights=area)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a_sum > 0, e_sum / a_sum, np.nan), span


def part_energy(f, out: Path) -> Path:
    """Each part's finishing map unrolled — along its long axis (the principal axis of the
    smallest moment of inertia, body x) across, the angle around that axis up: the shear
    power (W/m², the Coulomb slip work booked at the contact points, over the window), or
    the dissipated energy (J/m²) in a file without maps by mechanism; beside it the part's
    impact-energy spectrum. Colours are logarithmic over three decades below the largest
    bin; bins with no work are black."""
    keys = sorted(f["parts"], key=int)
    window = f["maps"].attrs.get("window_s") if "maps" in f else None
    fig, axes = plt.subplots(
        len(keys),
        2,
        figsize=(11, 1.2 + 2.0 * len(keys)),
        squeeze=False,
        gridspec_kw={"width_ratios": (3, 1)},
    )
    for (ax, spec), k in zip(axes, keys):
        g = f[f"parts/{k}"]
        shear = "maps/shear_work" in g and window
        amount = g["maps/shear_work"][()] / window if shear else g["energy"][()].sum(axis=1)
        density, span = unrolled_part(g["vertices"][()], g["faces"][()], amount)
        top = np.nanmax(density) if np.any(density > 0) else 1.0
        # (log colours: a short window's map is a few hot spots over a dim rest)
        image = ax.imshow(
            np.ma.masked_invalid(np.where(density > 0, density, np.nan).T),
            origin="lower",
            aspect="auto",
            cmap="magma",
            norm=LogNorm(vmin=1e-3 * top, vmax=top),
            extent=(*span, -180, 180),
        )
        ax.set_facecolor("black")  # (no work booked)
        if shear:
            stats = exposure_stats(
                g["maps/shear_work"][()], face_areas(g["vertices"][()], g["faces"][()]), window
            )
            title = (
                f"part {k}: {g.attrs['name']} — shear {stats['mean']:.3g} W/m², "
                f"CoV {stats['cov']:.2f}, under-exposed "
                f"{100 * stats['underexposed']:.0f} % of its area"
            )
        else:
            title = (
                f"part {k}: {g.attrs['name']} — {amount.sum() * 1e3:.3g} mJ, "
                f"CoV {g.attrs['energy_cov']:.2f}"
            )
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("around, deg")
        fig.colorbar(image, ax=ax, label="W/m²" if shear else "J/m²")
        if "impact_spectrum" in g:
            edges = g["impact_spectrum_edges"][()]
            spec.stairs(g["impact_spectrum"][()], edges, fill=True, color="tab:blue")
            spec.set_xscale("log")
            spec.set_title("impacts by ½m*v_n²", fontsize=9)
            spec.set_xlabel("J", fontsize=8)
            spec.grid(alpha=0.3)
        else:
            spec.set_axis_off()
    axes[-1, 0].set_xlabel("along the part's long axis, mm")
    what = "Shear power (finishing) on the parts" if window else "Energy dissipated on the parts"
    fig.suptitle(f"{what} over the measuring window", fontsize=10)
    fig.tight_layout()
    return save_png(fig, out / "part_energy.png")

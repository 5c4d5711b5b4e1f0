"""Figures and tables of the machine dynamics, mirroring the seed paper (Figs. 4–6, Table 3).

Every writer takes an output folder and returns the paths it wrote; each file is written
atomically.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..dynamics.model import MachineModel
from ..dynamics.steady import response_at
from ..dynamics.study import GammaResult, table3_rows
from ..dynamics.trajectory import mean_radius_point, point_amplitude, steady_window
from ..results import atomic_path
from .common import plt
from .common import save_png as _save

# the files the figures and the table below write into their folder (`vibrobowl motion
# --plots DIR`, whose --out may not be one of them)
FIGURES = (
    "fig4_displacement.png",
    "fig5_drive.png",
    "fig6_trajectories.png",
    "frequency_response.png",
    "table3.csv",
    "table3.md",
)


def fig4_displacements(result: GammaResult, out: Path) -> Path:
    """Fig. 4: x, y of the centre of mass and the tilt φ against time, from rest."""
    h = result.startup
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, i, label in zip(axes, (0, 1, 3), ("x, mm", "y, mm", "φ, rad")):
        scale = 1e3 if i < 3 else 1.0
        ax.plot(h.time, h.q[:, i] * scale, lw=0.7)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t, s")
    axes[0].set_title(f"Centre-of-mass displacement and tilt from rest, γ = {result.gamma_deg:g}°")
    fig.tight_layout()
    return _save(fig, out / "fig4_displacement.png")


def fig5_drive(
    result: GammaResult, model: MachineModel, frequencies: dict[str, float], out: Path
) -> Path:
    """Fig. 5: motor torque and shaft speed during the start-up; ``frequencies`` (Hz, as
    ``vibrobowl.design.natural_frequencies``) are marked on the speed axis."""
    h = result.startup
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a.plot(h.time, h.motor_torque, lw=0.9)
    a.axhline(model.max_torque, ls=":", c="gray", label=f"M_max = {model.max_torque:.2f} N·m")
    a.set_ylabel("motor torque M_d, N·m")
    a.legend(loc="upper right")
    b.plot(h.time, h.shaft_speed, lw=0.9, label="α̇")
    b.axhline(
        model.synchronous_speed,
        ls=":",
        c="gray",
        label=f"synchronous ω = {model.synchronous_speed:g} rad/s",
    )
    b.axhline(
        result.steady.shaft_speed,
        ls="--",
        c="C1",
        lw=0.8,
        label=f"steady Ω = {result.steady.shaft_speed:.2f} rad/s",
    )
    for f_hz, name in _resonances(frequencies):
        b.axhline(2 * np.pi * f_hz, c="C3", lw=0.5, alpha=0.5)
        b.text(h.time[-1], 2 * np.pi * f_hz, f" f0{name}", va="center", fontsize=7, color="C3")
    b.set_ylabel("shaft speed, rad/s")
    b.set_xlabel("t, s")
    b.legend(loc="lower right", fontsize=8)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    a.set_title(f"Drive at start-up, γ = {result.gamma_deg:g}°")
    fig.tight_layout()
    return _save(fig, out / "fig5_drive.png")


def _resonances(frequencies: dict[str, float]):
    """(f, name) per distinct natural frequency, Hz, for marking the plot."""
    names = {"x": "x", "y": "y", "z": "z", "phi": "φ", "theta": "θ", "psi": "ψ"}
    seen = {}
    for key, f_hz in frequencies.items():
        seen.setdefault(round(float(f_hz), 2), names[key])
    return sorted(seen.items())


def fig6_trajectories(
    results: list[GammaResult], mean_radius: float, center_height: float, out: Path
) -> Path:
    """Fig. 6: 3-D steady trajectories of the point on the mean radius, one panel per γ."""
    point = mean_radius_point(mean_radius, center_height)
    n = len(results)
    cols = min(3, n)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(4.2 * cols, 4.0 * rows))
    for k, r in enumerate(results):
        t = steady_window(r.steady)
        p = (r.steady.point(np.append(t, t[0]), point) - point) * 1e3
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.2)
        span = max(np.abs(p).max(), 0.1)
        for setlim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            setlim(-span, span)
        ax.set_xlabel("x, mm")
        ax.set_ylabel("y, mm")
        ax.set_zlabel("z, mm")
        a = r.point_amplitude * 1e3
        ax.set_title(
            f"γ = {r.gamma_deg:g}°\nA = ({a[0]:.2f}, {a[1]:.2f}, {a[2]:.2f}) mm", fontsize=9
        )
    fig.suptitle("Steady trajectory of the point on the mean radius R_t")
    fig.tight_layout()
    return _save(fig, out / "fig6_trajectories.png")


def fig_frequency_response(
    model: MachineModel, mean_radius: float, center_height: float, out: Path, gamma_deg: float
) -> Path:
    """Steady amplitude of the mean-radius point against shaft speed (resonance curve)."""
    point = mean_radius_point(mean_radius, center_height)
    speeds = np.linspace(5.0, 1.2 * model.synchronous_speed, 600)
    amps = np.array([point_amplitude(response_at(model, w), point) for w in speeds]) * 1e3
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, axis in enumerate("xyz"):
        ax.semilogy(speeds / (2 * np.pi), np.maximum(amps[:, i], 1e-4), label=f"A_{axis}1")
    ax.axvline(model.synchronous_speed / (2 * np.pi), ls=":", c="gray", label="synchronous")
    ax.set_xlabel("shaft frequency, Hz")
    ax.set_ylabel("amplitude, mm")
    ax.set_title(f"Steady amplitude of the mean-radius point vs shaft speed, γ = {gamma_deg:g}°")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    return _save(fig, out / "frequency_response.png")


def table3(results: list[GammaResult], out: Path) -> list[Path]:
    """Table 3 beside the paper's values, as CSV and Markdown."""
    rows = table3_rows(results)
    csv_path, md_path = out / "table3.csv", out / "table3.md"
    with atomic_path(csv_path) as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)

    def cell(v):
        return "–" if v is None else f"{v:.3f}"

    lines = [
        "| γ (deg) | A_x1 model | A_x1 paper | A_y1 model | A_y1 paper | A_z1 model | A_z1 paper |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            "| "
            + " | ".join(
                [f"{r['gamma_deg']:g}"]
                + [cell(r[f"A_{a}1_{src}_mm"]) for a in "xyz" for src in ("model", "paper")]
            )
            + " |"
        )
    lines.append("")
    lines.append("Amplitudes in mm (half peak-to-peak) of the point on the mean radius.")
    with atomic_path(md_path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return [csv_path, md_path]

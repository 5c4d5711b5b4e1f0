"""What a run reports: :class:`RunSummary`, the one source of the summary's keys, for the
JSON of ``vibrobowl run --json``, the ``summary`` attribute of the results file, the
columns of a sweep's ``summary.csv`` and the key table of docs/run.md
(``python -m vibrobowl.summary`` prints that table).

Each field says its unit and meaning; a value that cannot be measured in a run (no parts,
no energy on the wall) is ``None`` (JSON null). :class:`RunResult` is everything the run
measured, the summary with it, as the results file stores it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np


def _key(unit: str, meaning: str, default=dataclasses.MISSING):
    return field(default=default, metadata={"unit": unit, "meaning": meaning})


# the members of the summary's mapping-valued keys
SUBKEYS = {
    "bowl_amplitude_mm": ("x", "y", "z"),
    "tilt_amplitude_rad": ("phi", "theta", "psi"),
}
# the members of the summary's list-valued keys
LISTKEYS = {"part_p5_p95": ("p5", "p95"), "part_p5_p95_stderr": ("p5", "p95")}


@dataclass(frozen=True)
class RunSummary:
    """What ``vibrobowl run`` reports, SI units unless a key's name says otherwise."""

    circulation_rate_rad_s: float = _key(
        "rad/s",
        "the media's toroidal circulation rate over the window, + = counter-clockwise "
        "seen from above",
    )
    circulation_speed_mm_s: float = _key(
        "mm/s", "that rate × R_t (`bowl.mean_radius`; a `bowl.mesh`: its floor's lowest line)"
    )
    poloidal_rate_rad_s: float = _key(
        "rad/s",
        "the media's poloidal rate about the channel's centre circle, + = up the outer wall",
    )
    part_circulation_rate_rad_s: float | None = _key(
        "rad/s", "the parts' centres of mass, as the media's toroidal rate; null without parts"
    )
    media_count: int = _key("count", "grains in the run")
    part_count: int = _key("count", "parts in the run")
    lost_particles: int = _key(
        "count", "grains and parts thrown over the rim that came down outside the bowl"
    )
    simulated_time_s: float = _key("s", "simulated time of settling and vibration together")
    steps: int = _key("count", "time steps of settling and vibration together")
    time_step_s: float = _key("s", "the time step")
    wall_time_s: float = _key(
        "s",
        "wall-clock time of the run in this process, from solving the motion to the end "
        "of the measurement (the files not included; after `--resume`, the resumed part)",
    )
    particle_steps_per_s: float | None = _key(
        "1/s",
        "particles (grains and the parts' member spheres) × vibration steps ÷ wall "
        "time of the vibration",
    )
    wall_energy_J: float = _key(
        "J",
        "energy dissipated in contacts with the bowl's faces over the window (normal, "
        "tangential and rolling)",
    )
    part_energy_J: float = _key(
        "J", "energy dissipated in the parts' contacts over the window, summed over their faces"
    )
    wall_energy_cov: float | None = _key(
        "1",
        "area-weighted coefficient of variation of the energy density over the bowl's "
        "faces (0 = even); null when no energy was dissipated there",
    )
    part_energy_cov: float | None = _key(
        "1", "the same over all the parts' faces; null without parts"
    )
    energy_balance_error: float | None = _key(
        "1",
        "the absolute change of kinetic + potential + elastic + dissipated + escaped − "
        "wall work over the vibration, ÷ the wall's work; null when the wall did no work",
    )
    charge_mass_kg: float | None = _key(
        "kg", "the media's and the parts' mass (in coupled mode the bowl carries it)", default=None
    )
    bowl_amplitude_mm: dict | None = _key(
        "mm",
        '{"x", "y", "z"}: first-harmonic amplitude of the bowl\'s centre of mass over the '
        "window (phase-locked to the shaft angle); loaded in coupled mode, the prescribed "
        "motion's otherwise",
        default=None,
    )
    tilt_amplitude_rad: dict | None = _key(
        "rad", '{"phi", "theta", "psi"}: the same for the bowl\'s angles', default=None
    )
    shaft_speed_rad_s: float | None = _key(
        "rad/s", "the shaft's mean speed over the window", default=None
    )
    drive_power_W: float | None = _key(
        "W", "the mean mechanical power the motor delivers over the window, M_d·ω", default=None
    )
    circulation_rate_stderr_rad_s: float | None = _key(
        "rad/s",
        "standard error of `circulation_rate_rad_s`, from its rates over the window's "
        "blocks (`simulation.blocks`)",
        default=None,
    )
    steady: bool | None = _key(
        "bool",
        "whether the window's last two blocks agreed within `simulation.until_steady`'s "
        "tolerance (0.05 without it): the circulation rate, and with parts their shear CoV",
        default=None,
    )
    part_shear_power_W_m2: float | None = _key(
        "W/m²",
        "the parts' shear power (Coulomb slip work per area and time) over the window, "
        "area-weighted mean over all their faces: the finishing proxy; null without parts",
        default=None,
    )
    part_shear_cov: float | None = _key(
        "1", "area-weighted CoV of the parts' shear power over all their faces", default=None
    )
    part_p5_p95: list | None = _key(
        "W/m²", "[5th, 95th] area-weighted percentiles of the parts' shear power", default=None
    )
    part_underexposed_fraction: float | None = _key(
        "1",
        "the parts' area worked at less than half their mean shear power (each part's own "
        "mean), a fraction of their area",
        default=None,
    )
    part_shear_power_W_m2_stderr: float | None = _key(
        "W/m²", "standard error of `part_shear_power_W_m2` (block jackknife)", default=None
    )
    part_shear_cov_stderr: float | None = _key(
        "1", "standard error of `part_shear_cov`", default=None
    )
    part_p5_p95_stderr: list | None = _key("W/m²", "standard errors of `part_p5_p95`", default=None)
    part_underexposed_fraction_stderr: float | None = _key(
        "1", "standard error of `part_underexposed_fraction`", default=None
    )
    wall_wetted_area_m2: float | None = _key(
        "m²", "area of the bowl's faces any contact touched over the window", default=None
    )
    wall_shear_power_W_m2: float | None = _key(
        "W/m²", "the bowl's shear power over its wetted area (liner wear)", default=None
    )
    wall_shear_cov: float | None = _key(
        "1", "area-weighted CoV of the bowl's shear power over its wetted faces", default=None
    )
    output: str | None = _key("path", "the results file written", default=None)

    def __getitem__(self, key: str):
        """``summary["key"]``, as in the JSON (an unknown key is a KeyError)."""
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The summary's keys, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def to_dict(self) -> dict:
        """The summary as a JSON-able dict, keys in order."""
        return {k: getattr(self, k) for k in self.keys()}

    def with_output(self, path) -> RunSummary:
        """The same summary with ``output`` set to ``path``."""
        return dataclasses.replace(self, output=str(path))

    @classmethod
    def columns(cls) -> tuple[str, ...]:
        """The keys as a table's columns: a key whose value is a mapping or a pair gives
        one column a member, ``key.member`` (``bowl_amplitude_mm.x``, ``part_p5_p95.p5``
        …)."""
        out = []
        for k in cls.keys():
            members = SUBKEYS.get(k) or LISTKEYS.get(k)
            out += [f"{k}.{m}" for m in members] if members else [k]
        return tuple(out)

    @staticmethod
    def flat(summary: dict) -> dict:
        """A summary's mapping as :meth:`columns` name them (a missing value: None)."""
        out = {}
        for k in RunSummary.keys():
            value = summary.get(k)
            members = SUBKEYS.get(k)
            if members:
                out.update({f"{k}.{m}": (value or {}).get(m) for m in members})
            elif k in LISTKEYS:
                items = list(value or [None] * len(LISTKEYS[k]))
                out.update({f"{k}.{m}": v for m, v in zip(LISTKEYS[k], items)})
            else:
                out[k] = value
        return out

    @classmethod
    def markdown_table(cls) -> str:
        """The key table of docs/run.md (``key | unit | meaning``)."""
        rows = ["| key | unit | meaning |", "|---|---|---|"]
        rows += [
            f"| `{f.name}` | {f.metadata['unit']} | {f.metadata['meaning']} |"
            for f in dataclasses.fields(cls)
        ]
        return "\n".join(rows)


@dataclass
class RunResult:
    """What a run measured (SI units), as ``vibrobowl.results.run.write_run`` stores it."""

    summary: RunSummary
    time: np.ndarray  # (k,) s since the vibration started, circulation samples
    toroidal: np.ndarray  # (k,) rad, media's mean unwrapped toroidal angle
    poloidal: np.ndarray  # (k,) rad, mean unwrapped poloidal angle
    vertices: np.ndarray  # (V, 3) m, bowl mesh, body frame
    faces: np.ndarray  # (F, 3)
    wall_energy: np.ndarray  # (F, 3) J over the window: normal, tangential, rolling
    wall_energy_density: np.ndarray  # (F,) J/m² over the window, all three
    torus_energy: np.ndarray  # (toroidal_bins, poloidal_bins) J/m² (NaN: no face)
    positions: np.ndarray  # (n, 3) m, lab frame, at the end
    velocities: np.ndarray  # (n, 3) m/s
    radii: np.ndarray  # (n,) m
    snapshot_time: np.ndarray  # (k,) s since the vibration started
    snapshot_position: np.ndarray  # (k, n, 3) m, lab frame, f32
    snapshot_velocity: np.ndarray  # (k, n, 3) m/s, f32
    parts: list = field(default_factory=list)  # one dict a part (vibrobowl.stages)
    # the bowl's maps over the window: mechanism -> (F,) (metrics.exposure.MECHANISMS)
    wall_maps: dict = field(default_factory=dict)
    # the machine as the run kept it (vibrobowl.stages.measure): "time" (k,) s, "pose",
    # "velocity" (k, 6), "shaft_angle", "shaft_speed" (k,), "wall_force" (k, 6), "drive_power"
    # (k,) W, "unloaded_pose" (k, 6) — the unloaded motion at the same times — and "mode"
    machine: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)  # the metrics' series and derived figures
    # the wall map over toroidal angle × distance along the channel's cross-section
    # (vibrobowl.metrics.energy_maps.profile_map) and the channel's "mean_radius",
    # "center_height", "top", "floor_arc" (m)
    profile_map: dict = field(default_factory=dict)


if __name__ == "__main__":
    print(RunSummary.markdown_table())

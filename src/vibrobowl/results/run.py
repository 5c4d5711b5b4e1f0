"""The run's HDF5 file (``vibrobowl run --out FILE.h5``): what the run measured, written as
it is — the metrics are computed by the run (:mod:`vibrobowl.stages`), not here.

Schema of the file ``vibrobowl run --out FILE.h5`` writes (SI units; body frame for
the bowl; more datasets join as the run grows — parts, snapshots, XDMF):

=================================  =========  ==============================================
path                               shape      meaning
=================================  =========  ==============================================
``/`` attribute ``config``         str        the resolved scenario as YAML
``/`` attribute ``version``        str        vibrobowl version
``/`` attribute ``summary``        str        the run's JSON summary
``/metrics/time``                  (k,)       s since the vibration started
``/metrics/circulation_rate``      ()         rad/s, + = counter-clockwise seen from above
``/metrics/poloidal_rate``         ()         rad/s, + = up the outer wall
``/metrics/laps_per_minute``       ()         the circulation as laps around the bowl
``/metrics/spiral_pitch``          ()         m along R_t per poloidal turn (inf: none)
``/metrics/part_circulation_rate`` ()         rad/s, the parts' (only with parts)
``/metrics/part_laps_per_minute``  ()         (only with parts)
``/metrics/dissipated``            (k, 3)     J since the vibration started: normal,
                                              tangential, rolling (all contacts)
``/metrics/wall_work``             (k,)       J the moving wall did since then
``/metrics/dissipation_rate``      (k, 3)     W, d/dt of ``dissipated``
``/metrics/wall_power``            (k,)       W, d/dt of ``wall_work``
``/metrics/toroidal_angle``        (k,)       rad, mean unwrapped toroidal angle
``/metrics/poloidal_angle``        (k,)       rad, mean unwrapped poloidal angle
``/maps/wall_energy``              (F, 3)     J per bowl face over the window: normal,
                                              tangential, rolling
``/maps/torus_energy``             (T, P)     J/m², toroidal × poloidal bins (NaN: no face)
``/maps/wall_energy_density``      (F,)       J/m² per bowl face over the window (all
                                              components; the XDMF colours the bowl by it)
``/maps/wall/<mechanism>``         (F,)       per bowl face over the window: ``shear_work``
                                              (J, Coulomb slip work), ``archard_work`` (J,
                                              ∫F_n·|v_t|dt), ``impact_energy`` (J, ½m*v_n²
                                              at each onset), ``impact_count``,
                                              ``dissipated`` (J, the total)
``/maps/wall/<mechanism>_density`` (F,)       per area: J/m² (1/m² for ``impact_count``)
``/maps/wall/<mechanism>_rate``    (F,)       its rate per area over the window: W/m²
                                              (1/(m²·s) for ``impact_count``)
``/maps`` attribute ``window_s``   ()         s, the measuring window's length
``/metrics/mark_times``            (B+1,)     s, the window's start and its blocks' ends
``/metrics/block_circulation_rate`` (B,)      rad/s, the media's rate in each block
``/metrics/block_part_shear_cov``  (B,)       the parts' shear CoV in each block (NaN: no
                                              shear then; empty without parts): with the
                                              rates, what ``steady`` compares
``/maps/profile_energy``           (T, S)     J/m², toroidal angle × distance along the
                                              channel's cross-section (NaN: no face); any
                                              bowl. Attributes ``mean_radius``,
                                              ``center_height``, ``top``, ``floor_arc`` (m)
``/maps/profile_toroidal_edges``   (T+1,)     rad, its toroidal bins' edges
``/maps/profile_edges``            (S+1,)     m, its bins' edges along the cross-section
``/maps/profile_line``             (K, 2)     m, the cross-section (ρ, z) they measure:
                                              inner rim top (or the axis) → outer rim top
``/bowl/vertices``                 (V, 3)     m
``/bowl/faces``                    (F, 3)     vertex indices
``/media/position``                (n, 3)     m, lab frame, at the end
``/media/velocity``                (n, 3)     m/s
``/media/radius``                  (n,)       m
``/snapshots/time``                (k,)       s since the vibration started, every
                                              ``output.snapshot_interval``
``/snapshots/position``            (k, n, 3)  m, lab frame (f32)
``/snapshots/velocity``            (k, n, 3)  m/s (f32)
``/snapshots/bowl/vertices``       (k, V, 3)  m, lab frame (f32): the bowl's mesh at each
                                              snapshot, at ``/machine``'s pose then (a
                                              cubic Hermite spline through its samples)
``/snapshots/parts/<k>/vertices``  (k, V, 3)  m, lab frame (f32): part k's mesh at each
                                              snapshot, at its trajectory's sample then
``/media/cells``                   (n,)       0 … n−1 (int32): the grains as one-point
                                              cells, the XDMF's Polyvertex connectivity
``/xdmf/<i>/position``             (n, 3)     virtual datasets, no data of their own:
``/xdmf/<i>/velocity``             (n, 3)     snapshot i of ``/snapshots/position``,
``/xdmf/<i>/bowl``                 (V, 3)     ``velocity``, ``bowl/vertices``,
``/xdmf/<i>/part_<k>``             (V, 3)     ``parts/<k>/vertices``
``/xdmf/bowl/wall_energy_<c>``     (F,)       virtual: a column of ``/maps/wall_energy``
``/xdmf/part_<k>/energy_<c>``      (F,)       virtual: a column of ``/parts/<k>/energy``
                                              (c: normal, tangential, rolling)
``/parts/<k>/vertices``            (V, 3)     m, part k's mesh in its body frame (centre
                                              of mass, principal axes)
``/parts/<k>/faces``               (F, 3)     vertex indices
``/parts/<k>/energy``              (F, 3)     J per face over the window: normal,
                                              tangential, rolling (its members' contacts,
                                              at their contact points)
``/parts/<k>/energy_density``      (F,)       J/m² per face over the window
``/parts/<k>/maps/<mechanism>``    (F,)       per face of the part's mesh over the window,
                                              as ``/maps/wall/<mechanism>``: each contact
                                              booked at its contact point on the nearest
                                              face; ``_density`` and ``_rate`` beside each
``/parts/<k>/impact_spectrum``     (B,)       impacts on the part over the window by
                                              energy (counts; log bins, 4 a decade)
``/parts/<k>/impact_spectrum_edges`` (B+1,)   J, the bins' edges (the first bin also counts
                                              smaller impacts, the last larger ones)
``/parts/<k>/time``                (k,)       s since the vibration started
``/parts/<k>/trajectory``          (k, 7)     centre of mass (m, lab) and orientation
                                              quaternion (w, x, y, z; body → lab)
``/parts/<k>/members``             (s, 4)     member spheres: centre (body frame), radius
``/machine/time``                  (k,)       s since the vibration started, 16 samples
                                              a shaft revolution
``/machine/pose``                  (k, 6)     the bowl's x, y, z (m), φ, θ, ψ (rad): loaded
                                              in coupled mode, else the prescribed motion
``/machine/velocity``              (k, 6)     their rates, m/s and rad/s
``/machine/shaft_angle``           (k,)       rad
``/machine/shaft_speed``           (k,)       rad/s
``/machine/wall_force``            (k, 6)     the charge's force (N) and moment (N·m,
                                              about the bowl's centre of mass) on the bowl,
                                              lab frame
``/machine/drive_power``           (k,)       W, the motor's M_d·α̇
``/machine/unloaded_pose``         (k, 6)     the unloaded motion at the same times (the
                                              one a coupled run starts from)
=================================  =========  ==============================================

``/machine`` has the attributes ``mode`` (``motion.mode``), ``charge_mass`` (kg) and
``shaft_von_mises_MPa``, ``shaft_safety_factor``: the drive shaft's beam check
(``vibrobowl.shaft``) at the window's mean shaft speed and motor torque.
Each ``/parts/<k>`` also has the attributes ``name`` (shape or mesh file stem), ``group``
(index in the config's ``parts``), ``mass`` (kg), ``inertia`` (principal, kg·m²),
``deviation_mm`` and ``volume_ratio`` of its sphere fill, ``energy_cov`` (area-weighted
coefficient of variation of its energy density), and its shear power's uniformity
(``vibrobowl.metrics.exposure``): ``shear_mean`` (W/m²), ``shear_cov``, ``shear_p5``,
``shear_p95`` (W/m²), ``shear_underexposed`` (area fraction below half the mean).

Beside it, ``FILE.xdmf`` (XDMF 3) lets ParaView open the run (:mod:`vibrobowl.results.xdmf`
says how, and why the datasets above that it reads are there): one time step a snapshot
(``/snapshots/time``), each with the grid ``media`` (the grains at ``/snapshots/position``,
one vertex cell each, point data ``velocity`` and ``radius``), the grid ``bowl`` (its
triangles on ``/snapshots/bowl/vertices``) and a grid ``part_<k>`` per part (on
``/snapshots/parts/<k>/vertices``), all in the lab frame where the run had them. Every
per-face map is cell data of its mesh: each 1-D dataset of one value a face under ``/maps``
(``wall_energy_density``; ``/maps/wall/<name>`` as ``<name>``) or in ``/parts/<k>`` and
``/parts/<k>/maps`` (``energy_density``, ``<name>``), whatever its name, and the components
of the (F, 3) energies (``wall_energy_normal`` …, ``energy_normal`` …); they are totals over
the window, the same at every step. The last step is the last snapshot, the run's end when
``simulation.duration`` is a multiple of ``output.snapshot_interval``. A file without
snapshots shows one state: the grains at ``/media/position``, the meshes in their body
frames.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..config import Scenario
from .files import atomic_path
from .xdmf import write_view_datasets

RUN_SCHEMA = __doc__[__doc__.index("Schema of") :]


def write_run(path: str | Path, scenario: Scenario, result) -> None:
    """Write a :class:`vibrobowl.simulate.RunResult` to HDF5 (:data:`RUN_SCHEMA`),
    atomically."""
    summary = result.summary.to_dict()
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["config"] = scenario.to_yaml()
        f.attrs["version"] = __version__
        f.attrs["summary"] = json.dumps(summary)
        m = f.create_group("metrics")
        m["time"] = result.time
        m["toroidal_angle"] = result.toroidal
        m["poloidal_angle"] = result.poloidal
        m["circulation_rate"] = summary["circulation_rate_rad_s"]
        m["poloidal_rate"] = summary["poloidal_rate_rad_s"]
        extra = result.extra
        if "dissipated" in extra:
            for name in (
                "dissipated",
                "wall_work",
                "dissipation_rate",
                "wall_power",
                "spiral_pitch",
                "laps_per_minute",
            ):
                m[name] = extra[name]
        if result.parts:
            m["part_circulation_rate"] = summary["part_circulation_rate_rad_s"]
            m["part_laps_per_minute"] = extra["part_laps_per_minute"]
        f.create_dataset("maps/wall_energy", data=result.wall_energy, compression="gzip")
        f["maps/torus_energy"] = result.torus_energy
        maps = f["maps"]
        window = extra.get("window_s")
        _write_maps(
            maps.create_group("wall"), result.wall_maps, result.vertices, result.faces, window
        )
        if "window_s" in extra:
            maps.attrs["window_s"] = extra["window_s"]
            m["mark_times"] = extra["mark_times"]
            m["block_circulation_rate"] = extra["block_circulation_rate"]
            m["block_part_shear_cov"] = extra["block_part_shear_cov"]
        if result.profile_map:
            _write_profile_map(f, result.profile_map)
        f.create_dataset(
            "maps/wall_energy_density", data=result.wall_energy_density, compression="gzip"
        )
        f.create_dataset("bowl/vertices", data=result.vertices, compression="gzip")
        f.create_dataset("bowl/faces", data=result.faces, compression="gzip")
        for name, data in (
            ("position", result.positions),
            ("velocity", result.velocities),
            ("radius", result.radii),
        ):
            f.create_dataset(f"media/{name}", data=data, compression="gzip")
        f["snapshots/time"] = result.snapshot_time
        for name in ("position", "velocity"):
            f.create_dataset(
                f"snapshots/{name}", data=getattr(result, f"snapshot_{name}"), compression="gzip"
            )
        for k, part in enumerate(result.parts):
            _write_part(f.create_group(f"parts/{k}"), part)
        if result.machine:
            g = f.create_group("machine")
            g.attrs["mode"] = result.machine["mode"]
            g.attrs["charge_mass"] = summary["charge_mass_kg"]
            shaft = result.machine.get("shaft")
            if shaft:  # the drive shaft at the window's mean speed and motor torque
                g.attrs["shaft_von_mises_MPa"] = shaft["von_mises_MPa"]
                g.attrs["shaft_safety_factor"] = shaft["safety_factor"]
            for name in _MACHINE:
                g[name] = result.machine[name]
        write_view_datasets(f)  # (what the XDMF draws: the meshes posed at the snapshots)


def _write_profile_map(f, walls: dict) -> None:
    """``/maps/profile_*``: the wall map over toroidal angle × distance along the profile."""
    data = f.create_dataset("maps/profile_energy", data=walls["density"])
    for key in ("mean_radius", "center_height", "top", "floor_arc"):
        data.attrs[key] = float(walls[key])
    f["maps/profile_toroidal_edges"] = walls["toroidal_edges"]
    f["maps/profile_edges"] = walls["profile_edges"]
    f["maps/profile_line"] = walls["profile"]


_MACHINE = (
    "time",
    "pose",
    "velocity",
    "shaft_angle",
    "shaft_speed",
    "wall_force",
    "drive_power",
    "unloaded_pose",
)


def _write_maps(g, maps: dict, vertices, faces, window: float | None) -> None:
    """The maps by mechanism (J per face, a count for ``impact_count``) into group ``g``, and
    beside each its density, ``<mechanism>_density`` (J/m²; 1/m²), and its rate per area
    over the window, ``<mechanism>_rate`` (W/m²; 1/(m²·s))."""
    from ..metrics.energy_maps import face_areas

    area = face_areas(vertices, faces)
    for name, data in maps.items():
        g.create_dataset(name, data=data, compression="gzip")
        g.create_dataset(f"{name}_density", data=data / area, compression="gzip")
        if window:
            g.create_dataset(f"{name}_rate", data=data / (area * window), compression="gzip")


def _write_part(g, part: dict) -> None:
    mesh = part["mesh"]
    g.create_dataset("vertices", data=np.asarray(mesh.vertices), compression="gzip")
    g.create_dataset("faces", data=np.asarray(mesh.faces), compression="gzip")
    g.create_dataset("energy", data=part["energy"], compression="gzip")
    g.create_dataset("energy_density", data=part["energy_density"], compression="gzip")
    if "maps" in part:
        _write_maps(
            g.create_group("maps"),
            part["maps"],
            np.asarray(mesh.vertices),
            np.asarray(mesh.faces),
            part["window_s"],
        )
    if "impact_spectrum" in part:
        g["impact_spectrum"] = part["impact_spectrum"]
        g["impact_spectrum_edges"] = part["impact_spectrum_edges"]
    for key, value in part.get("shear", {}).items():
        g.attrs[f"shear_{key}"] = value
    g["time"] = part["time"]
    g["trajectory"] = part["trajectory"]
    g["members"] = np.column_stack([part["member_centers"], part["member_radii"]])
    g.attrs["name"] = part["name"]
    g.attrs["group"] = part["group"]
    g.attrs["mass"] = part["mass"]
    g.attrs["inertia"] = part["inertia"]
    g.attrs["deviation_mm"] = 1e3 * part["deviation"]
    g.attrs["volume_ratio"] = part["volume_ratio"]
    g.attrs["energy_cov"] = part["energy_cov"]

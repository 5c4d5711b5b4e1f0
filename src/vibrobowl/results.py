"""Result files: written atomically (a temporary file beside the target, then a rename).

Schema of the file ``vibrobowl motion --out FILE.h5`` writes (SI units):

=================================  =========  ==============================================
path                               shape      meaning
=================================  =========  ==============================================
``/`` attribute ``config``         str        the resolved scenario as YAML
``/`` attribute ``version``        str        vibrobowl version
``/gamma_deg``                     (n,)       separation angles γ, deg
``/natural_frequencies_hz``        (6,)       x y z φ θ ψ (attribute ``coords`` names them)
``/steady/shaft_speed``            (n,)       steady shaft speed Ω, rad/s
``/steady/amplitude``              (n, 6)     q_j = amplitude·cos(Ω·t + phase): m, rad
``/steady/phase``                  (n, 6)     rad
``/steady/point_amplitude``        (n, 3)     [A_x1, A_y1, A_z1] of the mean-radius point, m
``/startup/gamma_<γ>/time``        (k,)       s, run-up from rest
``/startup/gamma_<γ>/q``           (k, 6)     m, rad
``/startup/gamma_<γ>/qd``          (k, 6)     m/s, rad/s
``/startup/gamma_<γ>/shaft_angle`` (k,)       rad
``/startup/gamma_<γ>/shaft_speed`` (k,)       rad/s
``/startup/gamma_<γ>/motor_torque``(k,)       N·m
=================================  =========  ==============================================
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from . import __version__
from .config import Scenario
from .design import COORDS
from .dynamics.study import GammaResult
from .errors import UserError


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise UserError(f"cannot write '{path}': {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def gamma_label(gamma_deg: float) -> str:
    """Group name of one separation angle: ``gamma_90``, ``gamma_22.5``."""
    return f"gamma_{gamma_deg:g}"


def write_motion(path: str | Path, scenario: Scenario, results: list[GammaResult],
                 natural_frequencies: dict[str, float]) -> None:
    """Write the motion study to HDF5 (schema in this module's docstring), atomically."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["config"] = scenario.to_yaml()
        f.attrs["version"] = __version__
        f["gamma_deg"] = np.array([r.gamma_deg for r in results])
        nf = f.create_dataset("natural_frequencies_hz",
                              data=np.array([natural_frequencies[c] for c in COORDS]))
        nf.attrs["coords"] = " ".join(COORDS)
        steady = f.create_group("steady")
        steady["shaft_speed"] = np.array([r.steady.shaft_speed for r in results])
        steady["amplitude"] = np.array([r.steady.amplitude for r in results])
        steady["phase"] = np.array([r.steady.phase for r in results])
        steady["point_amplitude"] = np.array([r.point_amplitude for r in results])
        for r in results:
            if r.startup is None:
                continue
            g = f.create_group(f"startup/{gamma_label(r.gamma_deg)}")
            h = r.startup
            for name in ("time", "q", "qd", "shaft_angle", "shaft_speed", "motor_torque"):
                g.create_dataset(name, data=getattr(h, name), compression="gzip")


RUN_SCHEMA = """Schema of the file ``vibrobowl run --out FILE.h5`` writes (SI units; body frame for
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
``/bowl/vertices``                 (V, 3)     m
``/bowl/faces``                    (F, 3)     vertex indices
``/media/position``                (n, 3)     m, lab frame, at the end
``/media/velocity``                (n, 3)     m/s
``/media/radius``                  (n,)       m
``/snapshots/time``                (k,)       s since the vibration started, every
                                              ``output.snapshot_interval``
``/snapshots/position``            (k, n, 3)  m, lab frame (f32)
``/snapshots/velocity``            (k, n, 3)  m/s (f32)
``/parts/<k>/vertices``            (V, 3)     m, part k's mesh in its body frame (centre
                                              of mass, principal axes)
``/parts/<k>/faces``               (F, 3)     vertex indices
``/parts/<k>/energy``              (F, 3)     J per face over the window: normal,
                                              tangential, rolling (its members' contacts,
                                              spread by the face map)
``/parts/<k>/energy_density``      (F,)       J/m² per face over the window
``/parts/<k>/time``                (k,)       s since the vibration started
``/parts/<k>/trajectory``          (k, 7)     centre of mass (m, lab) and orientation
                                              quaternion (w, x, y, z; body → lab)
``/parts/<k>/members``             (s, 4)     member spheres: centre (body frame), radius
=================================  =========  ==============================================

Each ``/parts/<k>`` also has the attributes ``name`` (shape or mesh file stem), ``group``
(index in the config's ``parts``), ``mass`` (kg), ``inertia`` (principal, kg·m²),
``deviation_mm`` and ``volume_ratio`` of its sphere fill, ``energy_cov`` (area-weighted
coefficient of variation of its energy density).

Beside it, ``FILE.xdmf`` (XDMF 3) lets ParaView open the run: the grid ``media`` (points at
``/media/position`` with ``velocity`` and ``radius``), the grid ``bowl`` (triangles of
``/bowl/faces`` on ``/bowl/vertices``, cells coloured by ``wall_energy_density``) and a grid
``part_<k>`` per part (its mesh in its body frame, cells coloured by ``energy_density``: a
map of where the part was worked, not its place in the bowl). The bowl is drawn in its
body frame, the grains in the lab frame: the two differ by the bowl's displacement,
millimetres.
"""


def write_run(path: str | Path, scenario: Scenario, result) -> None:
    """Write a :class:`vibrobowl.simulate.RunResult` to HDF5 (:data:`RUN_SCHEMA`),
    atomically."""
    import json

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["config"] = scenario.to_yaml()
        f.attrs["version"] = __version__
        f.attrs["summary"] = json.dumps(result.summary)
        m = f.create_group("metrics")
        m["time"] = result.time
        m["toroidal_angle"] = result.toroidal
        m["poloidal_angle"] = result.poloidal
        m["circulation_rate"] = result.summary["circulation_rate_rad_s"]
        m["poloidal_rate"] = result.summary["poloidal_rate_rad_s"]
        extra = result.extra
        if "dissipated" in extra:
            for name in ("dissipated", "wall_work", "dissipation_rate", "wall_power",
                         "spiral_pitch", "laps_per_minute"):
                m[name] = extra[name]
        if result.parts:
            m["part_circulation_rate"] = result.summary["part_circulation_rate_rad_s"]
            m["part_laps_per_minute"] = extra["part_laps_per_minute"]
        f.create_dataset("maps/wall_energy", data=result.wall_energy, compression="gzip")
        f["maps/torus_energy"] = result.torus_energy
        f.create_dataset("maps/wall_energy_density", data=result.wall_energy.sum(axis=1)
                         / face_areas(result.vertices, result.faces), compression="gzip")
        f.create_dataset("bowl/vertices", data=result.vertices, compression="gzip")
        f.create_dataset("bowl/faces", data=result.faces, compression="gzip")
        for name, data in (("position", result.positions), ("velocity", result.velocities),
                           ("radius", result.radii)):
            f.create_dataset(f"media/{name}", data=data, compression="gzip")
        f["snapshots/time"] = result.snapshot_time
        for name in ("position", "velocity"):
            f.create_dataset(f"snapshots/{name}", data=getattr(result, f"snapshot_{name}"),
                             compression="gzip")
        for k, part in enumerate(result.parts):
            _write_part(f.create_group(f"parts/{k}"), part)


def _write_part(g, part: dict) -> None:
    from .metrics.energy_maps import uniformity

    mesh = part["mesh"]
    area = np.asarray(mesh.area_faces)
    total = part["energy"].sum(axis=1)
    g.create_dataset("vertices", data=np.asarray(mesh.vertices), compression="gzip")
    g.create_dataset("faces", data=np.asarray(mesh.faces), compression="gzip")
    g.create_dataset("energy", data=part["energy"], compression="gzip")
    g.create_dataset("energy_density", data=total / area, compression="gzip")
    g["time"] = part["time"]
    g["trajectory"] = part["trajectory"]
    g["members"] = np.column_stack([part["member_centers"], part["member_radii"]])
    g.attrs["name"] = part["name"]
    g.attrs["group"] = part["group"]
    g.attrs["mass"] = part["mass"]
    g.attrs["inertia"] = part["inertia"]
    g.attrs["deviation_mm"] = 1e3 * part["deviation"]
    g.attrs["volume_ratio"] = part["volume_ratio"]
    g.attrs["energy_cov"] = uniformity(total, area)["cov"] if total.sum() > 0 else np.nan


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle (m²)."""
    tri = np.asarray(vertices)[np.asarray(faces)]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def _part_grid(f, k: str, item) -> str:
    p = f"parts/{k}"
    faces = f[f"{p}/faces"]
    return f"""    <Grid Name="part_{k}" GridType="Uniform">
      <Topology TopologyType="Triangle" NumberOfElements="{faces.shape[0]}">
        {item(f, f"{p}/faces", kind="Int", precision=faces.dtype.itemsize)}
      </Topology>
      <Geometry GeometryType="XYZ">
        {item(f, f"{p}/vertices")}
      </Geometry>
      <Attribute Name="energy_density" AttributeType="Scalar" Center="Cell">
        {item(f, f"{p}/energy_density")}
      </Attribute>
    </Grid>
"""


def xdmf_path(h5_path: str | Path) -> Path:
    """The XDMF file beside a results file: FILE.h5 → FILE.xdmf."""
    return Path(h5_path).with_suffix(".xdmf")


def write_run_xdmf(h5_path: str | Path) -> Path:
    """Write the XDMF description of a results file written by :func:`write_run` (it reads
    the shapes from the file), atomically; returns its path."""
    h5_path = Path(h5_path)
    name = h5_path.name  # referenced relative to the XDMF file, which sits beside it

    def item(f, dataset, kind="Float", precision=8):
        shape = " ".join(str(d) for d in f[dataset].shape)
        return (f'<DataItem Dimensions="{shape}" NumberType="{kind}" Precision="{precision}" '
                f'Format="HDF">{name}:/{dataset}</DataItem>')

    with h5py.File(h5_path, "r") as f:
        n = f["media/position"].shape[0]
        n_faces = f["bowl/faces"].shape[0]
        text = f"""<?xml version="1.0" ?>
<Xdmf Version="3.0">
  <Domain>
    <Grid Name="media" GridType="Uniform">
      <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>
      <Geometry GeometryType="XYZ">
        {item(f, "media/position")}
      </Geometry>
      <Attribute Name="velocity" AttributeType="Vector" Center="Node">
        {item(f, "media/velocity", precision=f["media/velocity"].dtype.itemsize)}
      </Attribute>
      <Attribute Name="radius" AttributeType="Scalar" Center="Node">
        {item(f, "media/radius", precision=f["media/radius"].dtype.itemsize)}
      </Attribute>
    </Grid>
    <Grid Name="bowl" GridType="Uniform">
      <Topology TopologyType="Triangle" NumberOfElements="{n_faces}">
        {item(f, "bowl/faces", kind="Int", precision=f["bowl/faces"].dtype.itemsize)}
      </Topology>
      <Geometry GeometryType="XYZ">
        {item(f, "bowl/vertices")}
      </Geometry>
      <Attribute Name="wall_energy_density" AttributeType="Scalar" Center="Cell">
        {item(f, "maps/wall_energy_density")}
      </Attribute>
    </Grid>
{"".join(_part_grid(f, k, item) for k in sorted(f.get("parts", {}), key=int))}  </Domain>
</Xdmf>
"""
    out = xdmf_path(h5_path)
    with atomic_path(out) as tmp:
        tmp.write_text(text)
    return out

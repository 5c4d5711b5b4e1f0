"""The XDMF 3 description beside a run's HDF5 file, for ParaView, and the datasets of the HDF5
file that it draws from (:data:`RUN_SCHEMA <vibrobowl.results.run.RUN_SCHEMA>` lists them).

XDMF only points into the HDF5 file; it cannot move a mesh. So :func:`write_view_datasets`
writes into the results file what ParaView draws where the run had it:

- ``/media/cells`` (n,) int32, 0 … n−1: the connectivity of the grains' Polyvertex
  topology, one one-point cell a grain. VTK's XDMF 3 reader (ParaView's default for
  ``.xdmf``) makes no cells of a Polyvertex topology without one, and a grid without cells
  draws nothing;
- ``/snapshots/bowl/vertices`` (k, V, 3) f32: the bowl's mesh at each snapshot time, lab
  frame, r = c + R·r_body, with the pose (x, y, z, φ, θ, ψ) at the snapshot's time from a
  cubic Hermite spline through ``/machine/pose`` and its rates ``/machine/velocity``. The
  machine's samples (16 a shaft revolution, on its own steps) do not fall on the snapshots'
  times: a straight line between samples would miss a harmonic's peak by 2 % of its
  amplitude, the spline by under 10⁻⁴. The first snapshot, at t = 0, comes a step or so
  before the first sample, and the last, at the run's end, up to one sample interval after
  the last: there the spline extrapolates, to within about 10⁻³ of the amplitude
  (micrometres);
- ``/snapshots/parts/<k>/vertices`` (k, V, 3) f32: part k's mesh at each snapshot time, lab
  frame, posed by the sample of ``/parts/<k>/trajectory`` nearest in time. A run takes its
  snapshots at samples at which it records the trajectories too (``vibrobowl.observers``),
  so the nearest sample is the snapshot's own;
- ``/xdmf``: virtual datasets (HDF5's, no data of their own): ``/xdmf/<i>/position``,
  ``velocity``, ``bowl`` and ``part_<k>``, snapshot i of the series above, and
  ``/xdmf/bowl/wall_energy_<c>``, ``/xdmf/part_<k>/energy_<c>``, the columns of the (F, 3)
  energy maps (c: normal, tangential, rolling). The XDMF refers to whole datasets only:
  VTK's XDMF 3 reader skips a HyperSlab DataItem (its array type is unknown until read)
  and the XDMF 2 reader cannot read the ``file:/path|start:stride:count:dims`` form that
  XDMF 3 offers instead.

:func:`write_run_xdmf` then writes the XDMF: a temporal collection with one step a
snapshot, each step the grids ``media`` (the grains, point data ``velocity`` and
``radius``), ``bowl`` and ``part_<k>`` (the posed meshes, with every per-face map of the
file as cell data, :func:`face_maps`). The last step is the last snapshot: the run's end
when ``simulation.duration`` is a multiple of ``output.snapshot_interval``, else up to one
interval before it. The maps are totals over the measuring window, the same at every step.
A file without snapshots (``vibrobowl run`` always takes one at t = 0) gets one step
without a time: the grains at ``/media/position``, the bowl and the parts in their body
frames.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from .files import atomic_path

# the columns of the (F, 3) energy maps (/maps/wall_energy, /parts/<k>/energy)
ENERGY_COMPONENTS = ("normal", "tangential", "rolling")


def write_view_datasets(f: h5py.File) -> None:
    """Add to a results file open for writing (it holds everything else already) the
    datasets the XDMF draws from: ``/media/cells``, the meshes posed at the snapshot times
    and the virtual datasets of ``/xdmf`` (module docstring)."""
    n = f["media/position"].shape[0]
    _put(f, "media/cells", np.arange(n, dtype=np.int32))
    times = f["snapshots/time"][()]
    centre, rotation = bowl_poses(f, times)
    meshes = {"bowl": "snapshots/bowl/vertices"}
    _put(f, meshes["bowl"], posed(f["bowl/vertices"][()], centre, rotation))
    for k in _parts(f):
        g = f[f"parts/{k}"]
        centre, rotation = part_poses(g["time"][()], g["trajectory"][()], times)
        meshes[f"part_{k}"] = f"snapshots/parts/{k}/vertices"
        _put(f, meshes[f"part_{k}"], posed(g["vertices"][()], centre, rotation))
    series = {"position": "snapshots/position", "velocity": "snapshots/velocity", **meshes}
    for i in range(len(times)):
        for name, source in series.items():
            _virtual(f, f"xdmf/{i}/{name}", source, i)
    for owner, source in [("bowl", "maps/wall_energy")] + [
        (f"part_{k}", f"parts/{k}/energy") for k in _parts(f)
    ]:
        for c, component in enumerate(ENERGY_COMPONENTS):
            _virtual(f, f"xdmf/{owner}/{source.rsplit('/', 1)[1]}_{component}", source, c)


def _put(f: h5py.File, name: str, data: np.ndarray) -> None:
    f.create_dataset(name, data=data, compression="gzip" if data.size else None)


def _virtual(f: h5py.File, name: str, source: str, index: int) -> None:
    """A virtual dataset ``name``: ``source[index]`` (a 3-D source: one step of a series)
    or ``source[:, index]`` (a 2-D one: one column of a map), read in place."""
    d = f[source]
    whole = h5py.VirtualSource(".", source, shape=d.shape, dtype=d.dtype)  # ".": this file
    cut = (index,) if d.ndim == 3 else (slice(None), index)
    shape = d.shape[1:] if d.ndim == 3 else d.shape[:1]
    layout = h5py.VirtualLayout(shape=shape, dtype=d.dtype)
    layout[...] = whole[cut]
    f.create_virtual_dataset(name, layout)


def bowl_poses(f: h5py.File, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bowl's centre of mass (k, 3) m and rotation body → lab (k, 3, 3) at ``times``
    (s), from ``/machine``'s pose and rates by a cubic Hermite spline (one sample: that
    pose; no ``/machine``: at rest, the body frame)."""
    from scipy.interpolate import CubicHermiteSpline

    from ..dynamics.rotation import rotation_matrix

    times = np.asarray(times, dtype=float)
    q = np.zeros((len(times), 6))
    if "machine" in f and len(f["machine/time"]):
        t, first = np.unique(f["machine/time"][()], return_index=True)
        pose, rate = f["machine/pose"][()][first], f["machine/velocity"][()][first]
        if len(t) == 1:
            q[:] = pose[0]
        else:
            q = CubicHermiteSpline(t, pose, rate, axis=0)(times).reshape(len(times), 6)
    return q[:, :3], rotation_matrix(q[:, 3:])


def part_poses(
    time: np.ndarray, trajectory: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A part's centre of mass (k, 3) m and rotation body → lab (k, 3, 3) at the samples of
    its ``trajectory`` (centre, quaternion w x y z) nearest to ``times`` (no samples: the
    body frame)."""
    from scipy.spatial.transform import Rotation

    times = np.asarray(times, dtype=float)
    if not len(time):
        return np.zeros((len(times), 3)), np.broadcast_to(np.eye(3), (len(times), 3, 3))
    nearest = np.zeros(len(times), dtype=int)
    if len(time) > 1:
        after = np.clip(np.searchsorted(time, times), 1, len(time) - 1)
        nearest = np.where(times - time[after - 1] <= time[after] - times, after - 1, after)
    pose = trajectory[nearest]
    rotation = Rotation.from_quat(pose[:, [4, 5, 6, 3]]).as_matrix()  # (scipy: x y z w)
    return pose[:, :3], rotation.reshape(len(times), 3, 3)


def posed(vertices: np.ndarray, centre: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Body-frame vertices (V, 3) at k poses, r = c + R·r_body: (k, V, 3) float32."""
    return (centre[:, None, :] + vertices @ np.swapaxes(rotation, 1, 2)).astype(np.float32)


def face_maps(f: h5py.File, owner: str) -> list[tuple[str, str]]:
    """Every per-face map of the bowl (``owner="bowl"``) or of part k (``owner="k"``) in
    the file, as (cell array name, dataset path), sorted by name.

    A per-face map is any 1-D dataset of one value a face under ``/maps`` for the bowl (named
    by its path relative to ``/maps/wall`` below that, else to ``/maps``, ``/`` → ``_``), or
    under ``/parts/<k>/maps`` (relative to it) and directly in ``/parts/<k>`` (but
    ``time``) for a part; and the components of the (F, 3) energies in ``/xdmf/bowl`` and
    ``/xdmf/part_<k>``. A name that two datasets would share takes the later one's whole
    path."""
    if owner == "bowl":
        faces = f["bowl/faces"].shape[0]
        roots = [("maps/wall", True), ("maps", True), ("xdmf/bowl", False)]
    else:
        p = f"parts/{owner}"
        faces = f[f"{p}/faces"].shape[0]
        roots = [(f"{p}/maps", True), (p, False), (f"xdmf/part_{owner}", False)]
    found: dict[str, str] = {}
    seen: set[str] = set()
    for root, deep in roots:
        if root not in f:
            continue
        names: list[str] = []
        if deep:
            f[root].visit(names.append)
        else:
            names.extend(n for n in f[root] if n != "time")
        for rel in names:
            path = f"{root}/{rel}"
            d = f[path]
            if path in seen or not isinstance(d, h5py.Dataset) or d.shape != (faces,):
                continue
            seen.add(path)
            name = rel.replace("/", "_")
            found[path.replace("/", "_") if name in found else name] = path
    return sorted(found.items())


def xdmf_path(h5_path: str | Path) -> Path:
    """The XDMF file beside a results file: FILE.h5 → FILE.xdmf."""
    return Path(h5_path).with_suffix(".xdmf")


def write_run_xdmf(h5_path: str | Path) -> Path:
    """Write the XDMF description of a results file written by :func:`write_run
    <vibrobowl.results.run.write_run>` (it reads the shapes from the file), atomically;
    returns its path."""
    h5_path = Path(h5_path)
    with h5py.File(h5_path, "r") as f:
        grids = _Grids(f, h5_path.name)  # referenced relative to the XDMF, which sits beside it
        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        times = f["snapshots/time"][()] if "snapshots/time" in f else np.zeros(0)
        if len(times) and "xdmf/0" in f:
            series = ET.SubElement(
                domain, "Grid", Name="run", GridType="Collection", CollectionType="Temporal"
            )
            for i, t in enumerate(times):
                step = grids.step(series, f"snapshot_{i}")
                ET.SubElement(step, "Time", Value=repr(float(t)))
                grids.all(step, f"xdmf/{i}")
        else:
            grids.all(grids.step(domain, "final"), None)
    ET.indent(root)
    out = xdmf_path(h5_path)
    with atomic_path(out) as tmp:
        ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True)
    return out


def _parts(f: h5py.File) -> list[str]:
    return sorted(f.get("parts", {}), key=int)


class _Grids:
    """The XDMF grids of one results file ``f``, named ``name`` in the references."""

    def __init__(self, f: h5py.File, name: str):
        self.f, self.name = f, name
        self.maps = {"bowl": face_maps(f, "bowl")}
        self.maps.update({f"part_{k}": face_maps(f, k) for k in _parts(f)})

    @staticmethod
    def step(parent, name):
        return ET.SubElement(
            parent, "Grid", Name=name, GridType="Collection", CollectionType="Spatial"
        )

    def all(self, parent, step: str | None):
        """The grids ``media``, ``bowl`` and ``part_<k>`` of one snapshot (``step``: its
        group in ``/xdmf``), or of the file's static data (None: the grains at the end, the
        meshes in their body frames)."""
        f = self.f

        def at(name, static):
            return static if step is None else f"{step}/{name}"

        n = f["media/position"].shape[0]
        grid = ET.SubElement(parent, "Grid", Name="media", GridType="Uniform")
        top = ET.SubElement(grid, "Topology", TopologyType="Polyvertex")
        top.set("NumberOfElements", str(n))
        top.set("NodesPerElement", "1")
        top.append(self._hdf("media/cells") if "media/cells" in f else _inline(np.arange(n)))
        ET.SubElement(grid, "Geometry", GeometryType="XYZ").append(
            self._hdf(at("position", "media/position"))
        )
        self._attribute(grid, "velocity", "Vector", "Node", at("velocity", "media/velocity"))
        self._attribute(grid, "radius", "Scalar", "Node", "media/radius")
        self._mesh(parent, "bowl", "bowl/faces", at("bowl", "bowl/vertices"))
        for k in _parts(f):
            p = f"parts/{k}"
            self._mesh(parent, f"part_{k}", f"{p}/faces", at(f"part_{k}", f"{p}/vertices"))

    def _mesh(self, parent, name, faces, vertices):
        grid = ET.SubElement(parent, "Grid", Name=name, GridType="Uniform")
        top = ET.SubElement(grid, "Topology", TopologyType="Triangle")
        top.set("NumberOfElements", str(self.f[faces].shape[0]))
        top.append(self._hdf(faces))
        ET.SubElement(grid, "Geometry", GeometryType="XYZ").append(self._hdf(vertices))
        for array, path in self.maps[name]:
            self._attribute(grid, array, "Scalar", "Cell", path)

    def _attribute(self, grid, name, kind, centre, path):
        item = self._hdf(path)
        ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center=centre).append(item)

    def _hdf(self, path):
        d = self.f[path]
        item = ET.Element("DataItem", Dimensions=_dims(d.shape), Format="HDF")
        item.set("NumberType", {"i": "Int", "u": "UInt"}.get(d.dtype.kind, "Float"))
        item.set("Precision", str(d.dtype.itemsize))
        item.text = f"{self.name}:/{path}"
        return item


def _inline(values: np.ndarray) -> ET.Element:
    item = ET.Element("DataItem", Format="XML", NumberType="Int", Precision="4")
    item.set("Dimensions", _dims(values.shape))
    item.text = " ".join(str(int(v)) for v in values.ravel())
    return item


def _dims(shape) -> str:
    return " ".join(str(int(d)) for d in shape)

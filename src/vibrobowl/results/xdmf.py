"""The XDMF 3 description beside a run's HDF5 file, for ParaView (see :data:`RUN_SCHEMA
<vibrobowl.results.run.RUN_SCHEMA>` for what it shows)."""

from __future__ import annotations

from pathlib import Path

import h5py

from .files import atomic_path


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
        return (
            f'<DataItem Dimensions="{shape}" NumberType="{kind}" Precision="{precision}" '
            f'Format="HDF">{name}:/{dataset}</DataItem>'
        )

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

"""A run's XDMF file as a real reader sees it: VTK's XDMF reader (the ``vtk`` wheel on PyPI
ships VTK's XDMF 2 reader, vtkIOXdmf2; ParaView's default XDMF 3 reader is not in it), and
what it should see, from the results file."""

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
from vtkmodules.vtkIOXdmf2 import vtkXdmfReader


def read_xdmf(path) -> tuple[tuple[float, ...], dict]:
    """(the time steps the reader offers, {time: {grid name: grid}}) of an XDMF file; a file
    without time steps gives its one state under the time None. A grid is a dict: ``points``
    (p, 3), ``cell_sizes`` (c,) points a cell, ``connectivity``, ``cell_types``,
    ``cell_data`` and ``point_data`` ({name: array}), all copied out of VTK."""
    reader = vtkXdmfReader()
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    info = reader.GetOutputInformation(0)
    key = vtkStreamingDemandDrivenPipeline.TIME_STEPS()
    times = tuple(info.Get(key)) if info.Has(key) else ()
    states = {}
    for t in times or (None,):
        if t is None:
            reader.Update()
        else:
            reader.UpdateTimeStep(t)
        states[t] = _grids(reader.GetOutputDataObject(0))
    return times, states


def _grids(blocks) -> dict:
    out = {}
    for i in range(blocks.GetNumberOfBlocks()):
        # (the reader names a grid of a time step "name[step]")
        name = re.sub(r"\[\d+\]$", "", blocks.GetMetaData(i).Get(blocks.NAME()))
        grid = blocks.GetBlock(i)
        cells = grid.GetCells()
        out[name] = {
            "points": vtk_to_numpy(grid.GetPoints().GetData()).copy(),
            "cell_sizes": np.diff(vtk_to_numpy(cells.GetOffsetsArray())),
            "connectivity": vtk_to_numpy(cells.GetConnectivityArray()).copy(),
            "cell_types": np.array([grid.GetCellType(c) for c in range(grid.GetNumberOfCells())]),
            "cell_data": _arrays(grid.GetCellData()),
            "point_data": _arrays(grid.GetPointData()),
        }
    return out


def _arrays(data) -> dict:
    return {
        data.GetArrayName(i): vtk_to_numpy(data.GetArray(i)).copy()
        for i in range(data.GetNumberOfArrays())
    }


def part_points(f, k: int, t: float) -> np.ndarray:
    """Part k's body-frame vertices moved by the pose of its trajectory sample at time t
    (there must be one at t): c + R(q)·r, (V, 3)."""
    g = f[f"parts/{k}"]
    (row,) = np.flatnonzero(g["time"][()] == t)
    pose = g["trajectory"][row]
    w, u, r = pose[3], pose[4:], g["vertices"][()]
    # the rotation of r by the unit quaternion (w, u): r + 2w·u×r + 2u×(u×r)
    turned = r + 2 * w * np.cross(u, r) + 2 * np.cross(u, np.cross(u, r))
    return pose[:3] + turned


def check_references(xdmf, h5) -> None:
    """What the reader here cannot tell about ParaView's XDMF 3 reader: every DataItem of
    the XDMF is a whole HDF5 dataset of the results file, of the shape it declares (that
    reader skips a HyperSlab; this one cannot read XDMF 3's ``path|start:…`` form), and
    each Polyvertex topology holds its connectivity (0 … n−1: without one that reader
    makes no cells, this one makes them itself)."""
    root = ET.parse(xdmf).getroot()
    with h5py.File(h5) as f:
        for item in root.iter("DataItem"):
            assert item.get("Format") == "HDF" and item.get("ItemType") is None
            file, dataset = item.text.strip().split(":", 1)
            assert (Path(xdmf).parent / file).resolve() == Path(h5).resolve()
            shape = tuple(int(v) for v in item.get("Dimensions").split())
            assert f[dataset].shape == shape, dataset
        tops = [t for t in root.iter("Topology") if t.get("TopologyType") == "Polyvertex"]
        assert tops
        for top in tops:
            (item,) = top.iter("DataItem")
            n = int(top.get("NumberOfElements"))
            assert top.get("NodesPerElement") == "1"
            np.testing.assert_array_equal(f[item.text.strip().split(":", 1)[1]][()], np.arange(n))

"""Result files, one module a format: :mod:`.files` (atomic writes), :mod:`.motion` (the
motion study's HDF5), :mod:`.run` (the run's HDF5), :mod:`.xdmf` (ParaView's view of it)."""

from .files import atomic_path
from .motion import gamma_label, write_motion
from .run import RUN_SCHEMA, write_run
from .xdmf import write_run_xdmf, xdmf_path

__all__ = [
    "RUN_SCHEMA",
    "atomic_path",
    "gamma_label",
    "write_motion",
    "write_run",
    "write_run_xdmf",
    "xdmf_path",
]

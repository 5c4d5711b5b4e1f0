"""The motion study's HDF5 file.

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

from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..config import Scenario
from ..design import COORDS
from ..dynamics.study import GammaResult
from .files import atomic_path


def gamma_label(gamma_deg: float) -> str:
    """Group name of one separation angle: ``gamma_90``, ``gamma_22.5``."""
    return f"gamma_{gamma_deg:g}"


def write_motion(
    path: str | Path,
    scenario: Scenario,
    results: list[GammaResult],
    natural_frequencies: dict[str, float],
) -> None:
    """Write the motion study to HDF5 (schema in this module's docstring), atomically."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["config"] = scenario.to_yaml()
        f.attrs["version"] = __version__
        f["gamma_deg"] = np.array([r.gamma_deg for r in results])
        nf = f.create_dataset(
            "natural_frequencies_hz", data=np.array([natural_frequencies[c] for c in COORDS])
        )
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

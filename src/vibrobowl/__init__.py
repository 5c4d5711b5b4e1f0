"""vibrobowl: vibratory finishing in a toroidal bowl — machine dynamics and a Taichi DEM."""

import os as _os

# Taichi prints a banner to stdout on import, which would spoil `--json` output.
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")

__version__ = "0.1.0"

# Taichi's front end eased before Taichi is imported (it imports no Taichi itself)
from .kernels import front_end as _front_end  # noqa: F401

"""vibrobowl: vibratory finishing in a toroidal bowl — machine dynamics and a Taichi DEM."""

import os as _os

# Taichi prints a banner to stdout on import, which would spoil `--json` output.
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")

__version__ = "0.1.0"

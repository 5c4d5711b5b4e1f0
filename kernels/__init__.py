"""Taichi kernels of the vibrobowl DEM (installed as ``vibrobowl.kernels``).

The DEM engine (contact law, broad phase, wall contacts, integration) lands here; the host
side that orchestrates it lives in ``vibrobowl.dem``. Nothing here imports Taichi at package
import time, so ``vibrobowl`` commands that need no DEM start fast.
"""

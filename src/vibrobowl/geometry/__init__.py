"""Geometry: the bowl's wall mesh (and, later, the finger parts)."""

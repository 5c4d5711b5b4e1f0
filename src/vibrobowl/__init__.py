"""vibrobowl: vibratory finishing in a toroidal bowl — machine dynamics and a Taichi DEM."""

__version__ = "0.1.0"

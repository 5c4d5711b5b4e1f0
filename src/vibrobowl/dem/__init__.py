"""The DEM, host side: model (static), state (dynamic), engine (the loop)."""

"""Run metrics: circulation of the media and parts, energy maps."""

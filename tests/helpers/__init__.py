"""Helpers shared by the test modules: the repository's paths, the CLI in a subprocess,
finite differences. The DEM set-ups are in :mod:`helpers.dem`.

pyproject.toml puts tests/ on sys.path (``pythonpath``), so this package is imported as
``helpers`` from every test module, at any depth, and only under that name.
"""

import shutil
import subprocess
import sys
from pathlib import Path

if __name__ != "helpers":  # e.g. ``tests.helpers``: a second copy of every module-level object
    raise ImportError(f"import the test helpers as `helpers`, not `{__name__}`")

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
PAPER = CONFIGS / "paper.yaml"
QUICK = CONFIGS / "quick.yaml"


# The installed console script (the environment's own, beside this interpreter, or the one
# on PATH): the command-line tests run what a user runs.
VIBROBOWL = str(Path(sys.executable).parent / "vibrobowl")
if not Path(VIBROBOWL).is_file():
    VIBROBOWL = shutil.which("vibrobowl") or VIBROBOWL


def run_cli(*args, timeout=600, env=None):
    """``vibrobowl ARGS`` (the console script) in a subprocess (with the environment
    ``env``, default this process's): the completed process, output as text."""
    return subprocess.run(
        [VIBROBOWL, *args], capture_output=True, text=True, timeout=timeout, env=env
    )


def fd(f, t, h=1e-6):
    """Central difference of f at t (f of an array of times, or of one)."""
    return (f(t + h) - f(t - h)) / (2 * h)

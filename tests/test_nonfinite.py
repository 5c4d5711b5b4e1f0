"""Non-finite numbers (issue 24, item 2): no float key of the schema takes .inf, -.inf or
.nan; the error names the key, and the command line exits 2 without a traceback."""

import subprocess
import types
import typing

import pytest
from pydantic import BaseModel

from helpers import QUICK, VIBROBOWL
from vibrobowl import config
from vibrobowl.errors import ConfigError


def _cli(*args, timeout=120):
    """The installed console script, as a user runs it."""
    return subprocess.run([VIBROBOWL, *args], capture_output=True, text=True, timeout=timeout)


def _float_keys(model=config.Scenario, prefix=""):
    """Every key path of the schema that takes a float (a dict's entry by its default name,
    a list's by index 0)."""
    out = []
    for name, field in model.model_fields.items():
        path = f"{prefix}{name}"
        out += _annotation_keys(field.annotation, path)
    return out


def _annotation_keys(annotation, path):
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is float:
        return [path]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return _float_keys(annotation, path + ".")
    if origin is typing.Annotated:
        return _annotation_keys(args[0], path)
    if origin in (typing.Union, types.UnionType):
        keys = []
        for arg in args:
            keys += [k for k in _annotation_keys(arg, path) if k not in keys]
        return keys
    if origin is tuple:
        return _annotation_keys(args[0], path + ".0")
    if origin is dict:
        entry = {"Material": "ceramic", "ContactProps": "default"}[args[1].__name__]
        return _annotation_keys(args[1], f"{path}.{entry}")
    return []


FLOAT_KEYS = _float_keys()


def test_the_walk_finds_the_float_keys():
    assert len(FLOAT_KEYS) >= 76
    for key in (
        "simulation.duration",
        "bowl.center_height",
        "materials.ceramic.youngs_modulus",
        "media.radius",
        "media.radius.min",
        "parts.0.length_mm",
        "contacts.default.friction",
        "simulation.time_step",
        "machine.damping_ratio",
    ):
        assert key in FLOAT_KEYS


@pytest.mark.parametrize("value", [".inf", "-.inf", ".nan"])
def test_no_float_key_takes_a_non_finite_number(value):
    """Every float key of the schema, each on its own: exit-2 error naming the key."""
    data = {
        "parts": [{"shape": "proximal_phalanx"}],
        "media": {"radius": {"min": 1e-3, "max": 2e-3}},
    }
    for key in FLOAT_KEYS:
        sets = [f"{key}={value}"]
        if key == "machine.damping_ratio":
            sets = ["machine.damping=null", *sets]
        with pytest.raises(ConfigError) as err:
            config.from_mapping(data, sets)
        assert f"{key} = {value}: must be a finite number" in str(err.value), (key, err.value)


def test_the_cli_names_a_non_finite_key_without_a_traceback():
    p = _cli("run", str(QUICK), "--set", "simulation.duration=.inf")
    assert p.returncode == 2
    assert "simulation.duration = .inf: must be a finite number" in p.stderr
    assert "Traceback" not in p.stderr and "OverflowError" not in p.stderr

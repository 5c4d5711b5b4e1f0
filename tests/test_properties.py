"""Property-based tests of the config and sweep loaders (issue 24, item 6): random key paths,
values and YAML snippets give either a valid scenario (or sweep) or a ConfigError/UserError
whose message has one line per problem — never another exception; and the installed
console script exits 2 on them, without a traceback.

Deterministic (``derandomize``, no example database) and quick: a few hundred examples in
all, well under 30 s."""

import re
import subprocess
import tempfile
import time
import typing
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from helpers import PAPER, VIBROBOWL
from vibrobowl import config, sweep
from vibrobowl.errors import UserError

SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _keys(model=config.Scenario, prefix=""):
    """Every key path of the schema (dict entries by a default name, lists by index 0)."""
    out = []
    for name, field in model.model_fields.items():
        path = prefix + name
        out.append(path)
        for sub in _models(field.annotation):
            step = {"materials": ".ceramic", "contacts": ".default", "parts": ".0"}.get(name, "")
            out += _keys(sub, path + step + ".")
    return out


def _models(annotation):
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


KEYS = sorted(set(_keys()))
SEGMENTS = sorted({part for key in KEYS for part in key.split(".")})

# YAML a user might type: numbers of every spelling, the non-finite ones, strings that
# look like numbers, empty and nested collections, anchors, tags, broken syntax
SNIPPETS = [
    "5.0e7",
    "1e-3",
    "-2E+5",
    ".5",
    "-.5",
    "1_000",
    "0x1F",
    "0o17",
    "1e400",
    "-1e400",
    ".inf",
    "-.inf",
    ".nan",
    "NaN",
    "inf",
    "0",
    "-1",
    "1",
    "2",
    "0.0",
    "-0.0",
    "1.0",
    "360",
    "'5.0e7'",
    '"1e-3"',
    "''",
    "null",
    "~",
    "true",
    "false",
    "yes",
    "off",
    "[]",
    "{}",
    "[1, 2]",
    "[0.002, 0.003]",
    "{min: 1e-3, max: 2e-3}",
    "{min: 2e-3, max: 1e-3}",
    "{shape: proximal_phalanx}",
    "[{shape: distal_phalanx, count: 2}]",
    "[{mesh: x.stl}]",
    "auto",
    "steady",
    "startup",
    "f64",
    "ceramic",
    "from_springs",
    "2024-01-01",
    "2024-13-45",
    "12:30:00",
    "!!float abc",
    "!!int 0x",
    "!!binary aGVsbG8=",
    "!!str 1",
    "!!python/object:os.system",
    "&a [*a]",
    "[",
    "{a",
    ": :",
    "'unclosed",
    "a: b: c",
    "- - -",
    "? x",
    "|\n  text",
    "%TAG",
    "\t",
    "9" * 5000,
    "[" * 1200 + "]" * 1200,
    "{a: " * 300 + "1" + "}" * 300,
    "\x00",
    "\ufeff1",
    "é",
    "1 # a comment",
]
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["steel", "ceramic", "pa12", "auto", "m", "mm", "default"]),
)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(
            st.one_of(st.sampled_from(SEGMENTS), st.text(max_size=6)), inner, max_size=3
        )
    ),
    max_leaves=6,
)


def _flow(value) -> str:
    return (
        yaml.safe_dump(value, default_flow_style=True, width=10**6)
        .strip()
        .removesuffix("\n...")
        .strip()
    )


value_texts = st.one_of(st.sampled_from(SNIPPETS), values.map(_flow), st.text(max_size=30))
key_paths = st.one_of(
    st.sampled_from(KEYS),
    st.lists(
        st.one_of(
            st.sampled_from(SEGMENTS), st.integers(0, 3).map(str), st.text(min_size=1, max_size=6)
        ),
        min_size=1,
        max_size=5,
    ).map(".".join),
)
overrides = st.one_of(
    st.tuples(key_paths, value_texts).map("=".join),
    st.text(max_size=40),  # anything at all as a --set argument
)

PROBLEM = re.compile(r"  \S.*: .+")  # (a config's lines read '  key = value: reason')


def _one_line_per_problem(exc: UserError) -> None:
    """The message: one line, or a heading line and then one '  key: reason' line per
    problem; no empty line, nothing of a traceback."""
    assert type(exc).__name__ in ("ConfigError", "ModelError", "UserError")
    lines = str(exc).split("\n")
    assert lines[0].strip(), str(exc)
    assert "Traceback" not in str(exc)
    if len(lines) > 1:
        assert lines[0].endswith(":"), str(exc)
        for line in lines[1:]:
            assert PROBLEM.fullmatch(line), (line, str(exc))


def _valid_or_clear(build):
    try:
        return build()
    except UserError as exc:  # anything else fails the test, with the example
        _one_line_per_problem(exc)
        return None


@settings(max_examples=250, **SETTINGS)
@given(items=st.lists(overrides, min_size=1, max_size=4))
def test_random_overrides(items):
    scenario = _valid_or_clear(lambda: config.from_mapping({}, items))
    if scenario is not None:
        assert isinstance(scenario, config.Scenario)


documents = st.one_of(
    st.dictionaries(st.one_of(st.sampled_from(SEGMENTS), st.text(max_size=8)), values, max_size=4),
    st.dictionaries(st.sampled_from(KEYS), values, max_size=4),  # dotted keys as sections
    values,
)


@settings(max_examples=150, **SETTINGS)
@given(
    document=documents, raw=st.one_of(st.none(), st.sampled_from(SNIPPETS), st.text(max_size=60))
)
def test_random_config_files(document, raw):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "c.yaml"
        path.write_text(raw if raw is not None else yaml.safe_dump(document), encoding="utf-8")
        scenario = _valid_or_clear(lambda: config.load(path))
    if scenario is not None:
        assert isinstance(scenario, config.Scenario)


sweep_specs = st.fixed_dictionaries(
    {
        "axes": st.one_of(
            st.dictionaries(key_paths, st.lists(values, max_size=3), max_size=3), values
        ),
    },
    optional={
        "base": st.one_of(st.just(str(PAPER)), st.text(max_size=10), values),
        "set": st.one_of(st.dictionaries(key_paths, values, max_size=3), values),
        "combine": st.one_of(st.sampled_from(["product", "zip"]), values),
        "repeats": st.one_of(st.integers(-2, 5), st.integers(), values),
    },
)
extra_keys = st.dictionaries(st.text(max_size=6), values, max_size=2)


@settings(max_examples=120, **SETTINGS)
@given(spec=sweep_specs, extra=extra_keys, with_base=st.booleans())
def test_random_sweep_files(spec, extra, with_base):
    spec = {**extra, **spec}
    if with_base:
        spec = {**spec, "base": str(PAPER)}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "s.yaml"
        path.write_text(yaml.safe_dump(spec), encoding="utf-8")
        loaded = _valid_or_clear(lambda: sweep.load(path))
    if loaded is not None:
        assert isinstance(loaded, sweep.Sweep) and loaded.cases


@settings(max_examples=60, **SETTINGS)
@given(text=st.one_of(st.sampled_from(SNIPPETS), st.text(max_size=80)))
def test_random_sweep_file_texts(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "s.yaml"
        path.write_text(text, encoding="utf-8")
        _valid_or_clear(lambda: sweep.load(path))


@settings(max_examples=6, **SETTINGS)
@given(
    items=st.lists(
        st.tuples(st.sampled_from(KEYS), st.sampled_from(SNIPPETS)).map("=".join),
        min_size=1,
        max_size=3,
    )
)
def test_the_console_script_exits_2_without_a_traceback(items):
    """As a user runs it (vibrobowl design: the command that needs no simulation)."""
    args = [a for item in items for a in ("--set", item)]
    p = subprocess.run(
        [VIBROBOWL, "design", str(PAPER), *args, "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode in (0, 2), p.stderr
    assert "Traceback" not in p.stderr
    if p.returncode == 2:
        assert p.stderr.startswith("vibrobowl design: error: ") and p.stdout == ""


# What the properties found, kept as plain examples (each was another exception, or a
# message over several lines, before)
FOUND = [
    "machine.mass=!!int 0x",  # ValueError from PyYAML's constructor
    "machine.mass=!!float abc",
    "machine.mass=2024-13-45",  # a date that is none
    "machine.mass=" + "9" * 5000,  # Python reads at most 4300 digits
    "machine.mass=" + "[" * 3000 + "]" * 3000,  # RecursionError
    "bowl=[",  # PyYAML's message spans lines
    "bowl=a: b: c",
    "parts.²=1",  # a digit that int() does not read
    "parts.0.co\nunt=2",  # a key with a newline in it, in the message
    "simulation.seed=2147483648",  # Taichi takes an int32 (a TypeError at its start)
    "simulation.threads=1000000",
]


@pytest.mark.parametrize("item", FOUND)
def test_what_the_properties_found(item):
    items = ["parts=[{shape: distal_phalanx}]", item] if item.startswith("parts.") else [item]
    with pytest.raises(UserError) as err:
        config.from_mapping({}, items)
    _one_line_per_problem(err.value)


def test_a_sweep_of_absurdly_many_cases_is_refused_before_it_is_built(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"base: {PAPER}\naxes: {{machine.mass: [10, 12]}}\nrepeats: 1000000000\n")
    started = time.monotonic()
    with pytest.raises(UserError, match="2,000,000,000 cases, more than 10,000"):
        sweep.load(path)
    assert time.monotonic() - started < 5
    path.write_text(f"base: {PAPER}\naxes: {{simulation.seed: [2147483000]}}\nrepeats: 1000\n")
    with pytest.raises(UserError, match="take seeds up to 2147483999"):
        sweep.load(path)

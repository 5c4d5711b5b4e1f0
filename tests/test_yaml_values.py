"""One YAML reading for every file the tool reads (issue 24, item 1): a config file, a
``--set`` value, a sweep file's ``set:`` and axes, the cases' ``--set`` items and a sweep's
saved ``sweep.yaml`` give the same Python value for the same text — checked on one table."""

import math

import pytest

from helpers import PAPER
from vibrobowl import config, sweep
from vibrobowl.report import sweep as sweep_report

# (the text as a user writes it, the value every reader must give)
TABLE = [
    ("5.0e7", 5.0e7),  # YAML 1.1 (PyYAML's default) reads this one as a string
    ("1e-3", 1e-3),
    ("-2E+5", -2e5),
    ("2E+5", 2e5),
    ("1e3", 1000.0),
    (".5", 0.5),
    ("-.5", -0.5),
    ("+1.5", 1.5),
    ("1_000", 1000),
    ("12", 12),
    ("0", 0),
    ("'5.0e7'", "5.0e7"),  # quoted: a string, whatever it looks like
    ('"1e-3"', "1e-3"),
    ("'true'", "true"),
    ("steel", "steel"),
    ("true", True),
    ("false", False),
    ("null", None),
    ("~", None),
    (".inf", math.inf),
    ("-.inf", -math.inf),
    (".nan", math.nan),
    ("[1, 2.5e-3, '3e3']", [1, 2.5e-3, "3e3"]),
    ("{min: 1e-3, max: 2e-3}", {"min": 1e-3, "max": 2e-3}),
]
IDS = [text for text, _ in TABLE]


def same(a, b) -> bool:
    """Equal values of the same types (1000 is not 1000.0), NaN equal to NaN."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


@pytest.mark.parametrize("text,value", TABLE, ids=IDS)
def test_every_reader_gives_the_same_value(tmp_path, text, value):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"machine:\n  mass: {text}\n")
    assert same(config.read_yaml(cfg)["machine"]["mass"], value)  # what config.load reads

    assert same(config.parse_override(f"machine.mass={text}")[1], value)  # --set

    spec = tmp_path / "s.yaml"
    spec.write_text(
        f"base: {PAPER}\nset:\n  machine.mass: {text}\naxes:\n  machine.mass: [{text}]\n"
    )
    read = sweep.read_spec(spec)
    assert same(read.set_["machine.mass"], value)
    assert same(read.axes["machine.mass"][0], value)

    # a case's --set item, and the saved sweep.yaml, give the value back as it was
    item = sweep._item("machine.mass", value)
    assert same(config.parse_override(item)[1], value), item
    assert same(config.parse_yaml(config.dump_yaml({"v": value}))["v"], value)


def test_the_table_is_not_what_yaml_1_1_reads():
    """The table would catch PyYAML's default reading (so the test above can fail)."""
    import yaml

    differ = [t for t, v in TABLE if not same(yaml.safe_load(f"v: {t}")["v"], v)]
    assert {"5.0e7", "1e-3", "1e3", "-.5"} <= set(differ)
    with pytest.raises(AssertionError):  # nor would a dump the 1.1 way round-trip '5.0e7'
        assert same(config.parse_yaml(yaml.safe_dump({"v": "5.0e7"}))["v"], "5.0e7")


NUMBERS = ["5.0e7", "1e-3", "2E+5", ".5", "1_000", "1e3"]


@pytest.mark.parametrize("text", NUMBERS)
def test_a_number_reaches_the_scenario_alike(tmp_path, text):
    """Young's modulus (the sweep of issue 24) from a config file, from --set, and from a
    sweep's set: and axes: the same scenario value."""
    expected = config.parse_yaml(text)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        "bowl: {material: ceramic}\n"
        f"materials:\n  ceramic: {{density: 2500, youngs_modulus: {text}, poisson_ratio: 0.25}}\n"
    )
    from_file = config.load(cfg).materials["ceramic"].youngs_modulus
    from_set = config.load(PAPER, [f"materials.ceramic.youngs_modulus={text}"])
    from_set = from_set.materials["ceramic"].youngs_modulus
    spec = tmp_path / "s.yaml"
    key = "materials.ceramic.youngs_modulus"
    spec.write_text(f"base: {PAPER}\nset:\n  {key}: {text}\naxes:\n  machine.mass: [13.55]\n")
    (case,) = sweep.load(spec).cases
    from_sweep_set = config.load(PAPER, case.overrides).materials["ceramic"].youngs_modulus
    spec.write_text(f"base: {PAPER}\naxes:\n  {key}: [{text}, 1.0e9]\n")
    first = sweep.load(spec).cases[0]
    from_axis = config.load(PAPER, first.overrides).materials["ceramic"].youngs_modulus
    assert same(first.values[key], expected)
    for got in (from_file, from_set, from_sweep_set, from_axis):
        assert got == expected


def test_saved_sweep_reads_back_as_written(tmp_path):
    """A sweep's sweep.yaml, as `vibrobowl report` reads it: a material named '1e3' stays a
    string (PyYAML's dump would write it bare, and it would come back as 1000.0)."""
    spec = tmp_path / "s.yaml"
    spec.write_text(
        f"base: {PAPER}\n"
        "set: {materials.1e3.density: 7800, materials.1e3.youngs_modulus: 5.0e7,\n"
        "      materials.1e3.poisson_ratio: 0.3}\n"
        "axes:\n  bowl.material: [steel, '1e3']\n  machine.mass: [5.0e1, 1e1]\n"
        "combine: zip\n"
    )
    s = sweep.load(spec)
    assert [c.values for c in s.cases] == [
        {"bowl.material": "steel", "machine.mass": 50.0},
        {"bowl.material": "1e3", "machine.mass": 10.0},
    ]
    out = tmp_path / "out"
    sweep._folder(out)
    sweep._prepare(s, out, resume=False)
    sweep.write_table(s, out)
    saved, _ = sweep_report.load_rows(out)
    assert saved["axes"] == {"bowl.material": ["steel", "1e3"], "machine.mass": [50.0, 10.0]}
    assert [c["values"] for c in saved["cases"]] == [c.values for c in s.cases]
    assert config.load(PAPER, s.cases[1].overrides).bowl.material == "1e3"


def test_an_alias_bomb_is_refused(tmp_path):
    """'A billion laughs' (each level nine aliases of the last, 10^9 values expanded): the
    config and sweep readers and a --set value refuse it as a YAML problem, without
    expanding it (a walk of it would take minutes and a copy would not fit in memory); a
    config that reuses an anchor a few times still reads."""
    from vibrobowl.errors import ConfigError

    levels = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    levels += [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 10)]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(levels) + "\n")
    with pytest.raises(ConfigError, match="expands to more than 1,000,000 values"):
        config.load(bomb)
    with pytest.raises(ConfigError, match="expands to more than 1,000,000 values"):
        sweep.load(bomb)
    with pytest.raises(ConfigError, match="expands to more than 1,000,000 values"):
        config.load(PAPER, [f"bowl.material={{{', '.join(levels)}}}"])
    fine = tmp_path / "fine.yaml"
    fine.write_text(
        "materials:\n"
        "  ceramic: &m {density: 2500, youngs_modulus: 5.0e7, poisson_ratio: 0.25}\n"
        "  pa12: *m\n"
        "  steel: *m\n"
    )
    assert config.load(fine).materials["pa12"].density == 2500


def test_a_key_given_twice_is_refused(tmp_path):
    """A key written twice in one mapping (PyYAML would keep the last without a word, and
    the first value the user wrote would be lost) is refused with both lines, in a config,
    a sweep file and a --set value; a key that a merge (<<: *base) brings in may still be
    set again."""
    from vibrobowl.errors import ConfigError

    twice = tmp_path / "twice.yaml"
    twice.write_text("machine:\n  mass: 1\nbowl: {}\nmachine:\n  mass: 2\n")
    with pytest.raises(ConfigError, match=r"line 4.*'machine' is given twice \(first at line 1\)"):
        config.load(twice)
    with pytest.raises(ConfigError, match="'machine' is given twice"):
        sweep.load(twice)
    with pytest.raises(ConfigError, match="'mass' is given twice"):
        config.load(PAPER, ["machine={mass: 1, mass: 2}"])
    merged = tmp_path / "merged.yaml"
    merged.write_text("x: &m {mass: 3.0, inertia: null}\nmachine:\n  <<: *m\n  mass: 4.0\n")
    assert config.read_yaml(merged)["machine"] == {"mass": 4.0, "inertia": None}

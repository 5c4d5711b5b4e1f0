"""Config loading: the paper's tables, overrides, and a clean error for every bad input."""

import pydantic
import pytest

from helpers import run_cli
from vibrobowl import cli, config
from vibrobowl.config import from_mapping
from vibrobowl.errors import ConfigError


def test_paper_yaml_carries_tables_1_and_2(paper):
    m = paper.machine
    # Table 2
    assert m.mass == 13.55
    assert (m.inertia.phi, m.inertia.theta, m.inertia.psi) == (0.14678, 0.14678, 0.24755)
    assert m.stiffness.model_dump() == {
        "x": 47261,
        "y": 47261,
        "z": 29296,
        "phi": 1384,
        "theta": 1384,
        "psi": 680,
    }
    assert m.damping.model_dump() == {"x": 325, "y": 325, "z": 256, "phi": 5, "theta": 5, "psi": 5}
    assert (m.unbalance.mass, m.unbalance.eccentricity, m.unbalance.spacing) == (0.3, 0.03, 0.18)
    assert paper.bowl.mean_radius == 0.135
    d = m.drive
    assert (
        d.synchronous_speed,
        d.rated_power,
        d.bearing_diameter,
        d.bearing_friction,
        d.damping,
        d.breakdown_slip,
    ) == (150, 180, 0.02, 0.004, 0.001, 0.15)
    # Table 1
    s = m.springs
    assert (s.wire_diameter, s.coil_diameter, s.active_coils, s.pitch, s.helix_deg) == (
        1.25e-3,
        10e-3,
        5,
        5.45e-3,
        10,
    )
    assert (s.second_moment_area, s.count, s.mount_radius, s.mount_height) == (
        9.6e-14,
        6,
        0.120,
        0.130,
    )
    assert (s.youngs_modulus, s.shear_modulus, s.poisson_ratio) == (207e9, 80e9, 0.29)


def test_scenario_is_immutable(paper):
    with pytest.raises(pydantic.ValidationError):
        paper.machine.mass = 1.0


def test_resolved_yaml_round_trips(paper):
    again = config.from_mapping(config.parse_yaml(paper.to_yaml()))
    assert again == paper


def test_yaml_exponent_without_sign_is_a_number():
    assert config.parse_yaml("a: 5.0e7\nb: 1e-3\nc: 2") == {"a": 5.0e7, "b": 1e-3, "c": 2}


def test_overrides_apply_and_parse_yaml(paper_path):
    s = config.load(
        paper_path,
        [
            "machine.mass=14",
            "machine.unbalance.separation_deg=270",
            "parts.0.count=5",
            "machine.damping=null",
            "machine.damping_ratio=0.2",
            "media.radius={min: 2e-3, max: 3e-3}",
        ],
    )
    assert s.machine.mass == 14.0
    assert s.machine.unbalance.separation_deg == 270
    assert s.parts[0].count == 5
    assert s.machine.damping is None and s.machine.damping_ratio == 0.2
    assert (s.media.radius.min, s.media.radius.max) == (2e-3, 3e-3)


def test_an_override_of_one_media_amount_replaces_the_other(paper_path):
    """paper.yaml gives a fill level; --set media.count=N replaces it (and back), while
    one file or one override list giving both is still an error (BAD below)."""
    by_count = config.load(paper_path, ["media.count=300"])
    assert (by_count.media.count, by_count.media.fill_level) == (300, None)
    assert config.load(paper_path).media.fill_level == 0.5
    back = config.load(paper_path, ["media.count=300", "media.fill_level=null"])
    assert (back.media.count, back.media.fill_level) == (300, None)
    again = from_mapping({"media": {"count": 100}}, ["media.fill_level=0.2"])
    assert (again.media.count, again.media.fill_level) == (None, 0.2)
    # a file with only a fill level does not also take the count's default
    assert from_mapping({"media": {"fill_level": 0.3}}).media.count is None


def test_override_reaches_default_materials():
    s = config.from_mapping({}, ["materials.ceramic.density=2600"])
    assert s.materials["ceramic"].density == 2600
    assert s.materials["steel"].density == 7800  # the other defaults stay


# (override, the key path the message must name, a fragment of what is allowed)
BAD = [
    (["machine.mass=-1"], "machine.mass = -1", "greater than 0"),
    (["machine.mass=0"], "machine.mass = 0", "greater than 0"),
    (["machine.mass=heavy"], "machine.mass = 'heavy'", "must be a number"),
    (["machine.mass=true"], "machine.mass = True", "must be a number"),
    (["machine.stiffness.x=0"], "machine.stiffness.x = 0", "greater than 0"),
    (["machine.inertia.psi=-0.2"], "machine.inertia.psi = -0.2", "greater than 0"),
    (["machine.springs.count=0"], "machine.springs.count = 0", "at least 1"),
    (["machine.springs.count=2.5"], "machine.springs.count = 2.5", "whole number"),
    (
        ["simulation.keep_awake=maybe"],
        "simulation.keep_awake = 'maybe'",
        "must be true or false, or must be one of 'auto'",
    ),
    (["simulation.sort_every=-1"], "simulation.sort_every = -1", "at least 0"),
    (
        ["simulation.sort_every=often"],
        "simulation.sort_every = 'often'",
        "must be a whole number, or must be one of 'auto'",
    ),
    (
        ["machine.unbalance.separation_deg=360"],
        "machine.unbalance.separation_deg = 360",
        "less than 360",
    ),
    (
        ["machine.unbalance.separation_deg=-5"],
        "machine.unbalance.separation_deg = -5",
        "at least 0",
    ),
    (["bowl.tube_radius=0.135"], "bowl.tube_radius = 0.135", "smaller than bowl.mean_radius"),
    (
        ["bowl.central_column=true", "bowl.column_height=-1"],
        "bowl.column_height = -1",
        "must not be below the inner rim's top",
    ),
    (["contacts.default.restitution=0"], "contacts.default.restitution = 0", "greater than 0"),
    (["contacts.default.restitution=1.2"], "contacts.default.restitution = 1.2", "at most 1"),
    (["machine.massa=3"], "machine.massa = 3", "unknown key; allowed here: damping"),
    (
        ["bowl.resolution.radial=3"],
        "bowl.resolution.radial = 3",
        "allowed here: poloidal, toroidal",
    ),
    (["simulation.precision=f16"], "simulation.precision = 'f16'", "'f32' or 'f64'"),
    (["motion.startup_time=1e9"], "motion.startup_time = 1000000000.0", "at most 600"),
    (["simulation.time_step=-1e-5"], "simulation.time_step = -1e-05", "greater than 0"),
    (
        ["simulation.measure_from=2"],
        "simulation.measure_from = 2",
        "smaller than simulation.duration",
    ),
    (["media.material=wood"], "media.material = 'wood'", "must name a material"),
    (["media.radius={min: 3e-3, max: 2e-3}"], "media.radius.min = 0.003", "must not exceed max"),
    (
        ["media.fill_level=0.5", "media.count=5000"],
        "media.count = 5000",
        "exactly one of media.count and media.fill_level",
    ),
    (["machine.damping_ratio=0.2"], "machine.damping_ratio = 0.2", "not both"),
    (["contacts.steel-wood={}"], "contacts.steel-wood", "'a-b' with a and b in materials"),
    (["parts.0.shape=null"], "parts.0.shape = None", "exactly one of shape and mesh"),
    (
        ["parts.0.shape=middle_phalanx", "parts.0.tip_diameter_mm=8"],
        "parts.0.tip_diameter_mm = 8",
        "applies to the distal_phalanx only",
    ),
    (["machine.drive.breakdown_slip=1.5"], "machine.drive.breakdown_slip = 1.5", "less than 1"),
    (  # (the slip law's s_m² + s² underflows to 0 at the synchronous speed)
        ["machine.drive.breakdown_slip=1e-300"],
        "machine.drive.breakdown_slip = 1e-300",
        "at least 0.001",
    ),
]


@pytest.mark.parametrize("overrides,where,allowed", BAD, ids=[b[0][0] for b in BAD])
def test_bad_value_names_key_value_and_what_is_allowed(paper_path, overrides, where, allowed):
    with pytest.raises(ConfigError) as err:
        config.load(paper_path, overrides)
    msg = str(err.value)
    assert where in msg and allowed in msg, msg
    assert str(paper_path) in msg


@pytest.mark.parametrize("overrides", [b[0] for b in BAD[:4]] + [["bowl.tube_radius=0.2"]])
def test_cli_exits_2_with_one_message_no_traceback(paper_path, overrides, capsys):
    argv = ["design", str(paper_path)] + [a for o in overrides for a in ("--set", o)]
    assert cli.main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "error:" in cap.err and "Traceback" not in cap.err


def test_several_problems_are_reported_together(paper_path):
    with pytest.raises(ConfigError) as err:
        config.load(paper_path, ["machine.mass=-1", "bowl.rim_height=-2"])
    assert "machine.mass = -1" in str(err.value) and "bowl.rim_height = -2" in str(err.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml' not found"):
        config.load(tmp_path / "nope.yaml")


def test_unparsable_file_is_named_with_position(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("machine:\n  mass: [1, 2\n")
    with pytest.raises(ConfigError) as err:
        config.load(bad)
    assert "bad.yaml' is not valid YAML at line" in str(err.value)


def test_file_that_is_not_a_mapping(tmp_path):
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must hold a mapping"):
        config.load(bad)


@pytest.mark.parametrize("item", ["machine.mass", "=3", "machine..mass=3"])
def test_malformed_set_is_an_error(paper_path, item):
    with pytest.raises(ConfigError, match="expected KEY.PATH=VALUE"):
        config.load(paper_path, [item])


def test_set_through_a_value_is_an_error(paper_path):
    with pytest.raises(ConfigError, match="is a value"):
        config.load(paper_path, ["machine.mass.x=3"])


def test_console_script_bad_config(tmp_path):
    """The installed entry point itself: exit status 2, the message, no traceback."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("machine: {mass: -3}\n")
    proc = run_cli("motion", str(bad), "--json", timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "machine.mass = -3: must be greater than 0" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("key, value", [("poloidal", 100_000), ("toroidal", 10**6)])
def test_a_bowl_resolution_beyond_its_bound_is_refused(key, value):
    # at poloidal = 100 000 the tube's faces fell apart into none, and the run stopped in a
    # TypeError after the mesh's build
    with pytest.raises(ConfigError, match=f"bowl.resolution.{key}"):
        from_mapping({}, [f"bowl.resolution.{key}={value}"])


def test_a_sweep_file_given_as_a_config_and_the_other_way_round():
    # each named for what it is, with the command that runs it
    from helpers import QUICK
    from vibrobowl import sweep

    gamma = QUICK.parent / "sweep_gamma.yaml"
    with pytest.raises(ConfigError, match=r"is a sweep file .*`vibrobowl sweep .*sweep_gamma"):
        config.load(gamma)
    with pytest.raises(ConfigError, match=r"is a scenario config .*`vibrobowl run .*quick.yaml`"):
        sweep.load(QUICK)

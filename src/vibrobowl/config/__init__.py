"""Scenario configuration: YAML → a typed, validated, immutable :class:`Scenario`.

The key names are the contract of docs/design.md ("Config contract"); keys may be added,
none renamed. SI units throughout unless a key's name says otherwise (``separation_deg``,
``helix_deg``, ``linear_amplitude_mm``).

Loading goes: file → YAML mapping → ``--set a.b.c=value`` overrides (the value parsed as
YAML) → validation of the whole scenario, before any work starts. Every problem found is
reported as one line naming the key path, the value and what is allowed, collected into one
:class:`~vibrobowl.errors.ConfigError`.

The package is split by concern: :mod:`.schema` (the sections, their defaults and
validators, :class:`Scenario`), :mod:`.loader` (YAML, overrides, :func:`load`,
:func:`from_mapping`) and :mod:`.messages` (validation errors as one-line messages). Every
name is re-exported here, so ``from vibrobowl.config import X`` works as it did when this
was one module.
"""

from ..errors import ConfigError
from .loader import (
    _Dumper,
    _Loader,
    apply_override,
    dump_yaml,
    from_mapping,
    load,
    parse_override,
    parse_yaml,
    read_yaml,
)
from .messages import (
    _PHRASES,
    _TYPE_PHRASES,
    _allowed_keys,
    _data_path,
    _describe,
    _section_type,
    _show,
)
from .schema import (
    MAX_SEED,
    MAX_THREADS,
    Bowl,
    ContactProps,
    Coupon,
    Damping,
    Design,
    Drive,
    EnergyMap,
    Finishing,
    Fraction,
    Inertia,
    Machine,
    Material,
    Media,
    Motion,
    NonNegative,
    NonNegativeInt,
    Output,
    PartGroup,
    PoissonRatio,
    Positive,
    PositiveInt,
    RadiusRange,
    Resolution,
    Scenario,
    Simulation,
    SphereFill,
    Springs,
    Stiffness,
    Unbalance,
    _CrossCheck,
    _default_materials,
    _Section,
)

__all__ = [
    "MAX_SEED",
    "MAX_THREADS",
    "Bowl",
    "ConfigError",
    "ContactProps",
    "Coupon",
    "Damping",
    "Design",
    "Drive",
    "EnergyMap",
    "Finishing",
    "Fraction",
    "Inertia",
    "Machine",
    "Material",
    "Media",
    "Motion",
    "NonNegative",
    "NonNegativeInt",
    "Output",
    "PartGroup",
    "PoissonRatio",
    "Positive",
    "PositiveInt",
    "RadiusRange",
    "Resolution",
    "Scenario",
    "Simulation",
    "SphereFill",
    "Springs",
    "Stiffness",
    "Unbalance",
    "apply_override",
    "dump_yaml",
    "from_mapping",
    "load",
    "parse_override",
    "parse_yaml",
    "read_yaml",
]

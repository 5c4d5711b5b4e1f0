"""Loading a scenario: file → YAML mapping → ``--set a.b.c=value`` overrides (the value
parsed as YAML) → validation of the whole scenario, before any work starts.

Every problem found is reported as one line naming the key path, the value and what is
allowed (:mod:`vibrobowl.config.messages`), collected into one
:class:`~vibrobowl.errors.ConfigError`.
"""

from __future__ import annotations

import copy
import re
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ..errors import ConfigError
from .messages import _describe
from .schema import Scenario


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats: ``5.0e7`` and ``1e-3`` are numbers, and a
    key given twice in one mapping is an error.

    (YAML 1.1, PyYAML's default, reads an exponent without a sign as a string; PyYAML keeps
    the last of two equal keys without a word, so a value the user wrote would be dropped.)
    """

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            _refuse_repeated_keys(self, node)
        return super().construct_mapping(node, deep=deep)


def _refuse_repeated_keys(loader: yaml.SafeLoader, node: yaml.MappingNode) -> None:
    """Raise a :class:`yaml.constructor.ConstructorError` at the second of two equal keys
    written in ``node``. Keys a merge (``<<: *base``) brings in may be overridden: only the
    keys written in the mapping itself are compared."""
    seen: dict[Any, Any] = {}
    for key_node, _ in node.value:
        if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
            continue
        key = loader.construct_object(key_node)
        try:
            first = seen.setdefault(key, key_node.start_mark)
        except TypeError:  # (an unhashable key: the constructor refuses it next)
            continue
        if first is not key_node.start_mark:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"the key {key!r} is given twice (first at line {first.line + 1}); remove one",
                key_node.start_mark,
            )


class _Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper that knows :class:`_Loader`'s floats: a string such as ``'5.0e7'``
    is written quoted, so that it reads back as a string, not as a number."""


_FLOAT_12 = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
for _cls in (_Loader, _Dumper):
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def parse_yaml(text: str):
    """Parse YAML text as configs are parsed (safe, YAML 1.2 floats). Every failure is a
    :class:`yaml.YAMLError` (a value its tag cannot make, a number too long, nesting too
    deep, a document whose aliases expand it past ``MAX_VALUES`` included)."""
    try:
        data = yaml.load(text, Loader=_Loader)
        _check_expanded_size(data)
        return data
    except RecursionError:
        raise yaml.YAMLError("nested too deeply") from None
    except (ValueError, TypeError, OverflowError) as exc:  # a constructor's: !!int 0x, say
        if "digits" in str(exc):  # (Python reads integers of at most 4300 digits)
            raise yaml.YAMLError("an integer of more than 4300 digits") from None
        raise yaml.YAMLError(f"a value cannot be read ({exc})") from None


# The most values (mappings, lists and scalars, counted as often as aliases repeat them) a
# document may expand to: a config has hundreds; "a billion laughs" (nine aliases of nine
# aliases …) has 10^9 and would stall whatever walks it next.
MAX_VALUES = 1_000_000


def _check_expanded_size(data) -> None:
    """Raise :class:`yaml.YAMLError` when ``data``, its aliases expanded, holds more than
    ``MAX_VALUES`` values (the walk stops there)."""
    count, todo = 0, [data]
    while todo:
        node = todo.pop()
        count += 1
        if count > MAX_VALUES:
            raise yaml.YAMLError(
                f"the document expands to more than {MAX_VALUES:,} values (aliases that "
                "repeat aliases?)"
            )
        if isinstance(node, dict):
            todo.extend(node.keys())
            todo.extend(node.values())
        elif isinstance(node, list):
            todo.extend(node)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """' at line L, column C: what' of a YAML error, on one line."""
    where = ""
    mark = getattr(exc, "problem_mark", None)
    if mark is not None:
        where = f" at line {mark.line + 1}, column {mark.column + 1}"
    problem = getattr(exc, "problem", None) or str(exc)
    return where + ": " + " ".join(str(problem).split())


def dump_yaml(data: Any) -> str:
    """``data`` as YAML that :func:`parse_yaml` reads back as it was (block style, keys in
    their order)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False)


def read_yaml(path: str | Path, what: str = "config file") -> Any:
    """The YAML document in file ``path``, parsed by :func:`parse_yaml` (every file the tool
    reads goes through here, so that a value reads the same in a config, a sweep file or a
    saved sweep). ``what`` names the file in the messages ("config file", "sweep file").

    Raises :class:`ConfigError` naming the file for a missing, unreadable or unparsable one.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} '{path}' not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} '{path}' is a directory, not a YAML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{what} '{path}' cannot be read: {exc}") from None
    try:
        return parse_yaml(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} '{path}' is not valid YAML{_yaml_problem(exc)}") from None


def load(path: str | Path, overrides: typing.Sequence[str] = ()) -> Scenario:
    """Read a YAML config file, apply ``--set`` overrides, validate everything.

    Raises :class:`ConfigError` naming the file for a missing or unparsable file, and one
    line per bad key or value otherwise.
    """
    path = Path(path)
    data = read_yaml(path, "config file")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"config file '{path}' must hold a mapping of sections "
            f"(machine:, bowl:, ...), not a {type(data).__name__}"
        )
    if "base" in data and "axes" in data and not set(data) & set(Scenario.model_fields):
        raise ConfigError(
            f"config file '{path}' is a sweep file (base:, axes:), not a scenario: run it "
            f"with `vibrobowl sweep {path}`"
        )
    return from_mapping(data, overrides, source=str(path))


def from_mapping(
    data: dict[str, Any], overrides: typing.Sequence[str] = (), source: str = "<config>"
) -> Scenario:
    """Validate a config mapping (as parsed from YAML) after applying ``--set`` overrides."""
    data = copy.deepcopy(data)
    for name in ("materials", "contacts"):  # so that --set can reach into their defaults
        if name not in data:
            data[name] = Scenario.model_fields[name].default_factory()
            data[name] = {k: v.model_dump() for k, v in data[name].items()}
    amounts = set()  # media.count / media.fill_level, as the overrides set them
    for item in overrides:
        key, value = parse_override(item)
        apply_override(data, key, value)
        if key in _AMOUNTS and value is not None:
            amounts.add(key)
    if len(amounts) == 1 and isinstance(data.get("media"), dict):
        # one of the two ways to say how much media, given last, replaces the other
        other = (_AMOUNTS - amounts).pop().split(".")[1]
        data["media"][other] = None
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        lines = _describe(exc, data)
        raise ConfigError(
            f"invalid config '{source}':\n" + "\n".join(f"  {line}" for line in lines)
        ) from None


# The two ways of giving the amount of media (give one; an override of one replaces the other).
_AMOUNTS = {"media.count", "media.fill_level"}


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``a.b.c=value`` into the key path and the YAML-parsed value."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    shown = _quoted(item)
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {shown}: expected KEY.PATH=VALUE, e.g. machine.mass=14")
    try:
        value = parse_yaml(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"--set {shown}: the value is not valid YAML{_yaml_problem(exc)}"
        ) from None
    return key, value


def _quoted(text: str, most: int = 200) -> str:
    """``'text'`` on one line: a newline or another control character escaped, and the
    text cut short after ``most`` characters."""
    if len(text) > most:
        text = text[:most] + f"… ({len(text):,} characters)"
    return f"'{text}'" if text.isprintable() else repr(text)


def apply_override(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key = 'a.b.c'``, creating mappings on the way.

    List elements are addressed by index (``parts.0.count``).
    """
    parts = key.split(".")
    node: Any = data
    shown = key if key.isprintable() else repr(key)
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = _quoted(".".join(parts[: depth + 1]))
        if isinstance(node, list):
            number = part.isascii() and part.isdigit() and len(part) < 10
            if not number or int(part) >= len(node):
                raise ConfigError(f"--set {shown}: {here} must be an index below {len(node)}")
            index: Any = int(part)
        elif isinstance(node, dict):
            index = part
        else:
            raise ConfigError(
                f"--set {shown}: {_quoted('.'.join(parts[:depth]))} is a value "
                f"({node!r}), not a section with keys"
            )
        if last:
            node[index] = value
        else:
            if isinstance(node, dict) and not isinstance(node.get(index), (dict, list)):
                if node.get(index) is None:
                    node[index] = {}
            node = node[index]

"""Validation errors as messages: one line per problem, ``path = value: what is allowed``,
the path being the key path in the user's config (without pydantic's union-member tags).
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

from .schema import Scenario, _CrossCheck

_PHRASES = {
    "greater_than": "must be greater than {gt}",
    "greater_than_equal": "must be at least {ge}",
    "less_than": "must be less than {lt}",
    "less_than_equal": "must be at most {le}",
    "float_type": "must be a number",
    "finite_number": "must be a finite number (not .inf or .nan)",
    "int_type": "must be a whole number",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "model_type": "must be a mapping of keys",
    "dict_type": "must be a mapping of keys",
    "tuple_type": "must be a list",
    "missing": "is required",
}


_TYPE_PHRASES = {
    _PHRASES[k]
    for k in ("float_type", "int_type", "string_type", "bool_type", "model_type", "dict_type")
}


def _describe(exc: ValidationError, data: Any) -> list[str]:
    """One line per bad key: 'path = value: what is allowed'. Union alternatives merged."""
    merged: dict[str, tuple[Any, list[str]]] = {}
    for err in exc.errors(include_url=False):
        ctx = err.get("ctx") or {}
        cause = ctx.get("error")
        if isinstance(cause, _CrossCheck):
            prefix = _data_path(err["loc"], data)
            path = ".".join(p for p in (prefix, cause.path) if p)
            value, allowed = cause.value, cause.allowed
        else:
            path = _data_path(err["loc"], data, keep_last=err["type"] == "missing")
            value = err.get("input")
            if err["type"] == "extra_forbidden":
                allowed = "unknown key; allowed here: " + ", ".join(_allowed_keys(err["loc"][:-1]))
            elif err["type"] == "literal_error":
                allowed = f"must be one of {ctx.get('expected')}"
            else:
                allowed = _PHRASES.get(err["type"], err["msg"]).format(**ctx)
        entry = merged.setdefault(path or "(top level)", (value, []))
        if allowed not in entry[1]:
            entry[1].append(allowed)
    # A union (a number or a mapping, say) reports every alternative; where one alternative
    # got past the type check, the other's "must be a number" is noise.
    for path, (value, allowed) in list(merged.items()):
        deeper = any(p.startswith(path + ".") for p in merged)
        kept = [a for a in allowed if a not in _TYPE_PHRASES and not a.startswith("must be one of")]
        if deeper and not kept:
            del merged[path]
        elif kept:
            merged[path] = (value, kept)
    lines = []
    for path, (value, allowed) in merged.items():
        shown = "(missing)" if "is required" in allowed else _show(value)
        path = path if path.isprintable() else repr(path)  # (a key with a newline in it)
        lines.append(f"{path} = {shown}: {' '.join(', or '.join(allowed).split())}")
    return lines


def _show(value: Any) -> str:
    if isinstance(value, dict):
        return "{...}"
    if isinstance(value, float):  # as YAML writes it: .inf, -.inf, .nan
        if math.isfinite(value):
            return repr(value)
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    return repr(value) if isinstance(value, str) else str(value)


def _data_path(loc: tuple, data: Any, keep_last: bool = False) -> str:
    """The key path of ``loc`` in the user's data, without pydantic's union-member tags."""
    out: list[str] = []
    node = data
    for i, part in enumerate(loc):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, (list, tuple)) and isinstance(part, int) and part < len(node):
            node = node[part]
        elif keep_last and i == len(loc) - 1:
            pass  # the missing key itself
        else:
            continue  # a tag pydantic adds for a union member: not a key of the user's
        out.append(str(part))
    return ".".join(out)


def _allowed_keys(loc: tuple) -> list[str]:
    """Field names of the section at ``loc`` (walking the schema), for unknown-key errors."""
    model: Any = Scenario
    for part in loc:
        fields = getattr(model, "model_fields", None)
        if fields is None:
            return []
        if part in fields:
            model = _section_type(fields[part].annotation)
        # else: a list index, a dict key (a material's name) or a union tag: same section
    fields = getattr(model, "model_fields", None)
    return sorted(fields) if fields else []


def _section_type(annotation: Any) -> Any:
    """The config section class inside an annotation (Optional, tuple[...], dict[str, ...])."""
    origin = typing.get_origin(annotation)
    if origin is None:
        return annotation
    for arg in reversed(typing.get_args(annotation)):
        found = _section_type(arg)
        if isinstance(found, type) and issubclass(found, BaseModel):
            return found
    return annotation if origin not in (typing.Union, types.UnionType) else None

"""Parameters: a dataclass field with its unit, source and allowed values, and the one check of it.

Every user-settable value of spinefem is a field of a frozen dataclass declared with :func:`param`.
Its metadata carries

- ``unit``: the unit (``"-"`` if dimensionless), in the mm-N-MPa-s system;
- ``source``: where the default comes from (a citation, or the design note that set it);
- ``bounds``: an inclusive ``(low, high)`` range for numbers (``math.inf`` for an open end);
- ``choices``: the allowed values (names, or ``(False, True)``);
- ``doc``: what the value means.

:func:`validate` (called from ``__post_init__``) checks every field of a parameter dataclass
against its annotation and metadata; :func:`check` checks one value, for readers (TOML files, task
tables) that check a leaf before they build the dataclass, so that the message names their dotted
key. The rules, by the field's annotation:

- ``float``: a real number (not a bool), finite, within ``bounds``; an int is stored as a float;
- ``int``: an integer (not a bool), within ``bounds``;
- ``bool``: ``True`` or ``False``;
- ``str``: a string, one of ``choices`` if given;
- ``X | None``: None, or what X accepts;
- ``tuple[X, ...]``: a tuple, each element checked as X (with the field's bounds);
- a dataclass: an instance of it (or of the parameter class it refines, e.g. a subclass that
  only changes defaults); it checks itself in its own ``__post_init__``;
- anything else is not checked.

Every error is an :class:`spinefem.errors.InputError` of one line naming the parameter, the value,
what is allowed and the unit, e.g.
``Load.mass_kg = 250.0: must be <= 200 kg (allowed range [0, 200] kg)``.

A leaf module (it imports nothing of spinefem but the errors), so any module may declare
parameters without importing the configuration schema that collects them (:mod:`spinefem.config`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from collections.abc import Mapping
from typing import Any

from spinefem.errors import InputError

__all__ = ["check", "format_key", "format_value", "param", "validate"]

_NO_META: Mapping[str, Any] = types.MappingProxyType({})


def param(default: Any, unit: str, source: str, bounds: tuple[float, float] | None = None, *,
          choices: tuple[Any, ...] | None = None, doc: str = "") -> Any:
    """Declare a parameter field with its unit, source, allowed range (inclusive) or choices.

    ``default`` may be a frozen dataclass instance (a nested parameter set).
    """
    meta: dict[str, Any] = {"unit": unit, "source": source, "doc": doc}
    if bounds is not None:
        meta["bounds"] = bounds
    if choices is not None:
        meta["choices"] = choices
    return dataclasses.field(default=default, metadata=meta)


def format_value(value: Any) -> str:
    """A value as a user wrote it: true/false, 'text', 12 or 1.5 (shortest repr), short."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        text = str(int(value))
        return text if len(text) <= 20 else f"{text[:8]}...({len(text)} digits)"

    if isinstance(value, numbers.Real):
        return repr(float(value))
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def format_key(key: str) -> str:
    """A key as a message shows it: itself if printable, else quoted with escapes (one line)."""
    return key if key and key.isprintable() else repr(key)


def validate(obj: Any, name: str | None = None) -> None:
    """Check every field of the parameter dataclass ``obj`` (see the module docstring).

    ``name`` is how messages name ``obj`` (default: its class name); a field is named
    ``name.field``. An int given for a float field is replaced by the float (frozen or not).
    """
    prefix = type(obj).__name__ if name is None else name
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        checked = check(f"{prefix}.{f.name}", value, hints[f.name], f.metadata)
        if checked is not value:
            object.__setattr__(obj, f.name, checked)


def check(name: str, value: Any, tp: Any, meta: Mapping[str, Any] = _NO_META) -> Any:
    """Check one value against the annotation ``tp`` and field metadata ``meta``; return it.

    The value is returned as stored: an int for a float becomes a float, a tuple's elements
    likewise. ``name`` is the parameter's name in the message (a dotted key, say).
    """
    allowed, optional = _leaf_types(tp)
    if value is None:
        if optional:
            return None
        raise InputError(f"{name} = None: must be set")
    for t in allowed:
        if _is_a(value, t):
            return _check_as(name, value, t, meta)
    unit = meta.get("unit", "-")
    want = " or ".join(_wanted(t, unit) for t in allowed)
    raise InputError(f"{name} = {format_value(value)}: must be {want}")


# ------------------------------------------------------------------------------------------------


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The resolved field annotations of a dataclass (computed once per class)."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _leaf_types(tp: Any) -> tuple[tuple[Any, ...], bool]:
    """The types a value may have (None left out) and whether None is allowed."""
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = typing.get_args(tp)
        return tuple(a for a in args if a is not type(None)), type(None) in args
    return (tp,), False


def _base_parameter_class(cls: type) -> type:
    """The first dataclass of ``cls``'s line (``DiscAnatomy`` for its subclass ``L5S1Disc``)."""
    return [c for c in cls.__mro__ if dataclasses.is_dataclass(c)][-1]


def _is_a(value: Any, t: Any) -> bool:
    """Whether ``value`` has the kind of type ``t`` (types spinefem does not check: True)."""
    if t is bool:
        return isinstance(value, bool)
    if t is int:
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if t is float:
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if t is str:
        return isinstance(value, str)
    if typing.get_origin(t) is tuple:
        return isinstance(value, tuple)
    if isinstance(t, type) and dataclasses.is_dataclass(t):
        return isinstance(value, _base_parameter_class(t))
    return True


def _wanted(t: Any, unit: str) -> str:
    """What a type asks for, in words."""
    if t is float:
        return "a number" + _in_unit(unit)
    words = {bool: "true or false", int: "an integer", str: "a string"}
    if t in words:
        return words[t]
    if typing.get_origin(t) is tuple:
        return "a tuple"
    if isinstance(t, type) and dataclasses.is_dataclass(t):
        t = _base_parameter_class(t)
    name = getattr(t, "__name__", str(t))
    return ("an " if name[:1].lower() in "aeiou" else "a ") + name


def _in_unit(unit: str) -> str:
    return f" (in {unit})" if unit not in ("", "-") else ""


def _check_as(name: str, value: Any, t: Any, meta: Mapping[str, Any]) -> Any:
    """Check a value known to have the kind of type ``t``; return it as stored."""
    if typing.get_origin(t) is tuple:
        return _check_tuple(name, value, t, meta)
    out = value
    if t is float:
        try:
            out = value if type(value) is float else float(value)
        except OverflowError:  # an integer beyond the float range
            out = math.inf
        if not math.isfinite(out):
            raise InputError(f"{name} = {format_value(value)}: must be a finite number"
                             f"{_in_unit(meta.get('unit', '-'))}")
    elif t is int:
        out = value if type(value) is int else int(value)
    if t in (float, int) and "bounds" in meta:
        _check_bounds(name, value, out, meta)
    choices = meta.get("choices")
    if choices is not None and out not in choices:
        shown = ", ".join(c if isinstance(c, str) else format_value(c) for c in choices)
        raise InputError(f"{name} = {format_value(value)}: must be one of {shown}")
    return out


def _check_bounds(name: str, value: Any, number: float, meta: Mapping[str, Any]) -> None:
    lo, hi = meta["bounds"]
    unit = meta.get("unit", "-")
    u = f" {unit}" if unit not in ("", "-") else ""
    allowed = f"(allowed range [{lo:g}, {hi:g}]{u})"
    if number < lo:
        raise InputError(f"{name} = {format_value(value)}: must be >= {lo:g}{u} {allowed}")
    if number > hi:
        raise InputError(f"{name} = {format_value(value)}: must be <= {hi:g}{u} {allowed}")


def _check_tuple(name: str, value: tuple[Any, ...], t: Any, meta: Mapping[str, Any]) -> Any:
    """Each element of a ``tuple[X, ...]`` (or ``tuple[X, Y]``) checked as its type."""
    args = typing.get_args(t)
    if len(args) == 2 and args[1] is Ellipsis:
        types_ = (args[0],) * len(value)
    else:
        if len(args) != len(value):
            raise InputError(f"{name} = {format_value(value)}: must hold {len(args)} values")
        types_ = args
    out = tuple(check(f"{name}[{i}]", v, tp, meta)
                for i, (v, tp) in enumerate(zip(value, types_, strict=True)))
    if all(a is b for a, b in zip(out, value, strict=True)):
        return value
    return out

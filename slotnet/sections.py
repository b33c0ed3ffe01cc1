"""Typed config sections: one dataclass per YAML section, built and range-checked by one function.

    @dataclass(frozen=True)
    class CameraSettings:
        noise: float = setting(lo=0.0, hi=64.0)                  # a number in [0, 64]
        jpeg: tuple[int, int] = setting(lo=1, hi=100, pair=True)  # [lo, hi] with 1 <= lo <= hi <= 100
        where: dict[str, float] = setting(keys=("table", "edge"), lo=0.0, hi=1.0)  # weights per name
        mode: str = setting(choices=("fast", "exact"))

    camera = build_section(CameraSettings, cfg.canvas, "canvas")

Defaults live in the YAML files only (``datagen/defaults.yaml``, ``train/defaults.yaml`` ...): a field
has no default in code, so a key missing from the section is an error, and code and YAML cannot
disagree. :func:`section_keys` lists the keys a dataclass reads, so a test can check each one
against the defaults file. A field may read another key than its name (``setting(key="jitter_jpeg")``),
dotted to reach a nested mapping (``key="video_where"``). Every failure is one :class:`UserError`
line that names ``where.key``, what it must be, and the value given.
"""
from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from slotnet.config import get_dotted
from slotnet.errors import UserError

T = TypeVar("T")


@dataclass(frozen=True)
class Rule:
    """What one field accepts (beyond its annotated type)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # lo < value instead of lo <= value
    hi_open: bool = False  # value < hi
    pair: bool = False  # a [lo, hi] list, ordered, both inside [self.lo, self.hi]
    choices: tuple[Any, ...] | None = None
    keys: tuple[str, ...] | None = None  # a mapping whose keys are among these; lo/hi bound its values
    nullable: bool = False  # null (None) is accepted as "off / not set"
    key: str | None = None  # the YAML key, when it differs from the field name (dotted for nesting)

    def describe(self, integer: bool) -> str:
        kind = "integers" if integer else "numbers"
        if self.pair:
            lo_op, hi_op = ("<" if self.lo_open else "<="), ("<" if self.hi_open else "<=")
            text = f"[lo, hi] {kind} with {_bound_text(self, 'lo')} {lo_op} lo <= hi {hi_op} {_bound_text(self, 'hi')}"
            return text + (" or null" if self.nullable else "")
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        parts = []
        if self.lo is not None or self.hi is not None:
            left = "(" if self.lo_open else "["
            right = ")" if self.hi_open else "]"
            parts.append(f"in {left}{_fmt(self.lo, '-inf')}, {_fmt(self.hi, 'inf')}{right}")
        text = " ".join(parts) or ("an integer" if integer else "a value of the right type")
        return text + (" or null" if self.nullable else "")


def _fmt(value: float | None, none: str) -> str:
    if value is None:
        return none
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _bound_text(rule: Rule, side: str) -> str:
    return _fmt(getattr(rule, side), "-inf" if side == "lo" else "inf")


def setting(*, lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
            pair: bool = False, choices: tuple[Any, ...] | None = None, keys: tuple[str, ...] | None = None,
            nullable: bool = False, key: str | None = None) -> Any:
    """A dataclass field with no code default, read from the YAML section by :func:`build_section`."""
    rule = Rule(lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, pair=pair, choices=choices, keys=keys,
                nullable=nullable, key=key)
    return dataclasses.field(metadata={"rule": rule})


def _rule(f: dataclasses.Field) -> Rule:
    return f.metadata.get("rule", Rule())


def section_keys(cls: type) -> list[str]:
    """The YAML keys (relative to the section, dotted) that ``cls`` reads, in field order."""
    return [_rule(f).key or f.name for f in dataclasses.fields(cls)]


_MISSING = object()


def _is_number(value: Any, integer: bool) -> bool:
    kinds = (int,) if integer else (int, float)
    return isinstance(value, kinds) and not isinstance(value, bool)


def _in_bounds(value: float, rule: Rule) -> bool:
    if rule.lo is not None and (value <= rule.lo if rule.lo_open else value < rule.lo):
        return False
    if rule.hi is not None and (value >= rule.hi if rule.hi_open else value > rule.hi):
        return False
    return True


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    args = typing.get_args(tp)
    if args and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True
    return tp, False


def _convert(name: str, tp: Any, value: Any, rule: Rule) -> Any:
    """The value as the annotated type, or ``ValueError`` with what it must be."""
    tp, optional = _strip_optional(tp)
    if value is None:
        if rule.nullable or optional:
            return None
        raise ValueError(rule.describe(tp is int))
    origin = typing.get_origin(tp)
    if rule.choices is not None:
        if value not in rule.choices:
            raise ValueError(rule.describe(False))
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError("true or false")
        return value
    if tp in (int, float):
        integer = tp is int
        if not _is_number(value, integer) or not _in_bounds(float(value), rule):
            raise ValueError(rule.describe(integer) if (rule.lo is not None or rule.hi is not None)
                             else ("an integer" if integer else "a number"))
        return int(value) if integer else float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError("a string")
        return value
    if origin is tuple:
        item_types = typing.get_args(tp)
        item = item_types[0] if item_types else float
        integer = item is int
        variadic = len(item_types) == 2 and item_types[1] is Ellipsis
        if not isinstance(value, (list, tuple)) or not all(_is_number(v, integer) for v in value):
            raise ValueError(rule.describe(integer) if rule.pair else f"a list of {'integers' if integer else 'numbers'}")
        if not variadic and item_types and len(value) != len(item_types):
            raise ValueError(rule.describe(integer) if rule.pair else f"a list of {len(item_types)} numbers")
        values = tuple(int(v) if integer else float(v) for v in value)
        if rule.pair and not (len(values) == 2 and values[0] <= values[1] and all(_in_bounds(v, rule) for v in values)):
            raise ValueError(rule.describe(integer))
        if not rule.pair and not all(_in_bounds(v, rule) for v in values):
            raise ValueError(rule.describe(integer) + " (each item)")
        return values
    if origin in (dict, Mapping) or tp in (dict, Mapping) or origin is typing.get_origin(Mapping[str, Any]):
        if not isinstance(value, Mapping):
            raise ValueError("a mapping" + (f" with keys among {', '.join(rule.keys)}" if rule.keys else ""))
        if rule.keys is not None and not set(value) <= set(rule.keys):
            raise ValueError(f"a mapping with keys among {', '.join(rule.keys)}")
        args = typing.get_args(tp)
        item = args[1] if len(args) == 2 else Any
        if item in (int, float):
            integer = item is int
            for k, v in value.items():
                if not _is_number(v, integer) or not _in_bounds(float(v), rule):
                    raise ValueError(f"a mapping whose values are {rule.describe(integer)} ({k}: {v!r})")
            return {k: (int(v) if integer else float(v)) for k, v in value.items()}
        return dict(value)
    if origin is list or tp is list:
        if not isinstance(value, list):
            raise ValueError("a list")
        return list(value)
    return value


def build_section(cls: type[T], section: Mapping[str, Any], where: str, **fixed: Any) -> T:
    """``cls`` built from the YAML mapping ``section`` (named ``where`` in errors).

    Every field's key must be present (defaults come from the YAML defaults file); types and rules
    are checked here. ``fixed`` sets fields that are not read from YAML (derived values). An empty
    ``where`` is the top level of the config: errors then name the bare key."""
    if not isinstance(section, Mapping):
        raise UserError(f"config: {where} must be a mapping, got {section!r}")
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name in fixed:
            values[f.name] = fixed[f.name]
            continue
        rule = _rule(f)
        key = rule.key or f.name
        name = f"{where}.{key}" if where else key
        value = get_dotted(section, key, _MISSING)
        if value is _MISSING:
            raise UserError(f"config: {name} is missing (every key has a default in the package's defaults YAML)")
        try:
            values[f.name] = _convert(f.name, hints[f.name], value, rule)
        except ValueError as err:
            raise UserError(f"config: {name} must be {err}, got {value!r}") from None
    return cls(**values)

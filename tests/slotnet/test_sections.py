"""slotnet.sections: typed config sections built from YAML mappings, one error line per bad key."""
from __future__ import annotations

from dataclasses import dataclass

import pytest

from slotnet.errors import UserError
from slotnet.sections import build_section, section_keys, setting


@dataclass(frozen=True)
class Example:
    prob: float = setting(lo=0.0, hi=1.0)
    steps: int = setting(lo=1)
    jpeg: tuple[int, int] = setting(lo=1, hi=100, pair=True)
    weights: dict[str, float] = setting(keys=("a", "b"), lo=0.0, hi=1.0)
    mode: str = setting(choices=("fast", "exact"))
    flag: bool = setting()
    gain: float = setting(lo=0.0, hi=1.0, hi_open=True, key="nested.gain")
    limit: float | None = setting(lo=0.0, nullable=True)


GOOD = {"prob": 1, "steps": 3, "jpeg": [60, 95], "weights": {"a": 0.5}, "mode": "fast", "flag": True,
        "nested": {"gain": 0.25}, "limit": None}


def test_build_converts_types():
    built = build_section(Example, GOOD, "canvas")
    assert built == Example(prob=1.0, steps=3, jpeg=(60, 95), weights={"a": 0.5}, mode="fast", flag=True, gain=0.25, limit=None)
    assert isinstance(built.prob, float) and isinstance(built.jpeg, tuple)
    assert section_keys(Example) == ["prob", "steps", "jpeg", "weights", "mode", "flag", "nested.gain", "limit"]


@pytest.mark.parametrize(("key", "value", "needle"), [
    ("prob", 1.5, "canvas.prob must be in [0, 1], got 1.5"),
    ("prob", True, "canvas.prob must be"),
    ("steps", 0, "canvas.steps must be in [1, inf]"),
    ("steps", 2.5, "canvas.steps must be"),
    ("jpeg", [95, 60], "canvas.jpeg must be [lo, hi] integers with 1 <= lo <= hi <= 100, got [95, 60]"),
    ("jpeg", [0, 60], "canvas.jpeg must be [lo, hi] integers"),
    ("weights", {"c": 0.1}, "keys among a, b"),
    ("weights", {"a": 2.0}, "values are in [0, 1]"),
    ("mode", "slow", "canvas.mode must be one of 'fast', 'exact'"),
    ("flag", 1, "canvas.flag must be true or false"),
    ("nested", {"gain": 1.0}, "canvas.nested.gain must be in [0, 1), got 1.0"),
    ("limit", -1.0, "canvas.limit must be in [0, inf] or null"),
])
def test_bad_values_are_one_line_naming_the_key(key, value, needle):
    section = dict(GOOD, **{key: value})
    with pytest.raises(UserError) as info:
        build_section(Example, section, "canvas")
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_key_is_an_error_not_a_code_default():
    section = {k: v for k, v in GOOD.items() if k != "mode"}
    with pytest.raises(UserError, match=r"canvas\.mode is missing"):
        build_section(Example, section, "canvas")


def test_fixed_fields_are_not_read():
    section = {k: v for k, v in GOOD.items() if k != "steps"}
    assert build_section(Example, section, "canvas", steps=7).steps == 7

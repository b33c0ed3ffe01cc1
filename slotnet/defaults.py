"""slotnet/defaults.yaml, the one place the inference sections' defaults live (framing, arrival, refine),
and a section of it with given keys over it."""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from slotnet.config import read_yaml
from slotnet.sections import build_section

DEFAULTS_YAML = Path(__file__).resolve().with_name("defaults.yaml")
T = TypeVar("T")
S = TypeVar("S", bound="DefaultsSection")


@functools.lru_cache(maxsize=1)
def _defaults() -> dict[str, Any]:
    return read_yaml(DEFAULTS_YAML)


def defaults_section(cls: type[T], name: str, given: dict[str, Any]) -> T:
    """Section ``name`` of slotnet/defaults.yaml with the keys of ``given`` over it, built as ``cls``
    (:func:`slotnet.sections.build_section`: one-line :class:`UserError` naming ``name.key``)."""
    return build_section(cls, {**_defaults()[name], **given}, name)


class DefaultsSection:
    """The constructors of a typed section of slotnet/defaults.yaml: a frozen dataclass of
    :func:`slotnet.sections.setting` fields that subclasses this and names its ``SECTION``."""

    SECTION: ClassVar[str]

    @classmethod
    def defaults(cls: type[S]) -> S:
        return cls.from_mapping({})

    @classmethod
    def from_mapping(cls: type[S], given: dict[str, Any]) -> S:
        """The section's keys of ``given`` over slotnet/defaults.yaml's; one-line :class:`UserError` on a bad value."""
        return defaults_section(cls, cls.SECTION, given)

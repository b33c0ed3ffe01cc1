"""The task registry: ``datagen/tasks.yaml``, shipped in the package (or the file named by ``$SLOTNET_TASKS``).

A task is a (pick object, placement object) pair such as "egg in egg carton". Each task carries
the paper's counts as metadata (``paper_images`` object-centric photos, ``paper_synthetic``
generated triplets; ``None`` when the task is not in the paper's statistics table), whether it is
one of the paper's 9 evaluation tasks, and the renderer family + parameters the procedural source
uses to draw it::

    from datagen.tasks import get_task, resolve_tasks
    spec = get_task("egg in egg carton")       # also accepts the slug "egg_in_egg_carton" or an alias
    spec.family, spec.params["cavity"]         # "grid_tray", "round"
    resolve_tasks(["all"])                     # the whole registry, in file order
"""
from __future__ import annotations

import difflib
import functools
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from slotnet.errors import UserError
from slotnet.triplets import slugify

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

FAMILIES = ("grid_tray", "compartment", "flat_seat", "narrow_slot", "holder")
TASKS_ENV = "SLOTNET_TASKS"
_REQUIRED = ("name", "pick", "placement", "family", "params")


@dataclass(frozen=True)
class TaskSpec:
    """One task of the registry. ``params`` are the renderer family's parameters (JSON-able)."""

    name: str
    slug: str
    pick: str
    placement: str
    family: str  # grid_tray | compartment | flat_seat | narrow_slot | holder
    paper_images: int | None
    paper_synthetic: int | None
    eval_task: bool
    params: dict[str, Any]
    aliases: tuple[str, ...] = field(default=())  # other spellings accepted by get_task


def tasks_path() -> Path | Traversable:
    """The registry file: ``$SLOTNET_TASKS`` if set, else the package's own ``tasks.yaml`` (importlib.resources)."""
    override = os.environ.get(TASKS_ENV)
    if override:
        return Path(override)
    return resources.files("datagen").joinpath("tasks.yaml")


def _normalise(name: str) -> str:
    """'Egg  in egg-carton' and 'egg_in_egg_carton' both -> 'egg in egg carton'."""
    return " ".join(slugify(name).split("_"))


def _opt_count(path: Path | Traversable, where: str, entry: dict, key: str) -> int | None:
    value = entry.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise UserError(f"{path}: {where}.{key} must be a non-negative integer or null, got {value!r}")
    return value


def _parse(path: Path | Traversable, data: Any) -> tuple[TaskSpec, ...]:
    if not isinstance(data, dict) or not isinstance(data.get("tasks"), list):
        raise UserError(f"{path}: field 'tasks' must be a list of task mappings")
    specs: list[TaskSpec] = []
    seen: dict[str, str] = {}
    for index, entry in enumerate(data["tasks"]):
        where = f"tasks[{index}]"
        if not isinstance(entry, dict):
            raise UserError(f"{path}: {where} must be a mapping, got {type(entry).__name__}")
        for key in _REQUIRED:
            if key not in entry:
                raise UserError(f"{path}: {where}.{key} is missing")
        name = entry["name"]
        if not isinstance(name, str) or not slugify(name):
            raise UserError(f"{path}: {where}.name must be a non-empty string, got {name!r}")
        where = f"tasks[{index}] ({name!r})"
        family = entry["family"]
        if family not in FAMILIES:
            raise UserError(f"{path}: {where}.family {family!r} is not one of {', '.join(FAMILIES)}")
        params = entry["params"]
        if not isinstance(params, dict) or "object" not in params:
            raise UserError(f"{path}: {where}.params must be a mapping with an 'object' key")
        aliases = entry.get("aliases") or []
        if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
            raise UserError(f"{path}: {where}.aliases must be a list of strings")
        eval_task = entry.get("eval_task", False)
        if not isinstance(eval_task, bool):
            raise UserError(f"{path}: {where}.eval_task must be true or false, got {eval_task!r}")
        spec = TaskSpec(
            name=name,
            slug=slugify(name),
            pick=str(entry["pick"]),
            placement=str(entry["placement"]),
            family=family,
            paper_images=_opt_count(path, where, entry, "paper_images"),
            paper_synthetic=_opt_count(path, where, entry, "paper_synthetic"),
            eval_task=eval_task,
            params=dict(params),
            aliases=tuple(aliases),
        )
        for spelling in (name, *aliases):
            norm = _normalise(spelling)
            if norm in seen:
                raise UserError(f"{path}: {where}.name {spelling!r} duplicates task {seen[norm]!r}")
            seen[norm] = name
        specs.append(spec)
    return tuple(specs)


@functools.lru_cache(maxsize=8)
def _load(path: Path | Traversable) -> tuple[TaskSpec, ...]:
    if not path.is_file():
        raise UserError(f"{path}: task registry not found (set ${TASKS_ENV}, or reinstall the package: it ships datagen/tasks.yaml)")
    try:
        # the C loader where libyaml is built in: the registry is parsed once per (worker) process
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as err:
        raise UserError(f"{path}: not valid YAML: {err}") from err
    return _parse(path, data)


def all_tasks() -> list[TaskSpec]:
    """Every task of the registry, in file order."""
    return list(_load(tasks_path()))


def eval_tasks() -> list[TaskSpec]:
    """The paper's evaluation tasks (``eval_task: true``)."""
    return [t for t in all_tasks() if t.eval_task]


def get_task(name: str) -> TaskSpec:
    """Look up a task by name, slug or alias (case and separators ignored).

    An unknown name is a :class:`UserError` naming the registry file and listing close matches.
    """
    specs = all_tasks()
    by_spelling: dict[str, TaskSpec] = {}
    for spec in specs:
        for spelling in (spec.name, *spec.aliases):
            by_spelling[_normalise(spelling)] = spec
    wanted = _normalise(str(name))
    if wanted in by_spelling:
        return by_spelling[wanted]
    close = difflib.get_close_matches(wanted, list(by_spelling), n=5, cutoff=0.5)
    names = list(dict.fromkeys(by_spelling[c].name for c in close))
    hint = f"; close matches: {', '.join(repr(n) for n in names)}" if names else ""
    raise UserError(
        f"{tasks_path()}: unknown task {name!r} (--task){hint}; 'all' takes the whole registry of {len(specs)} tasks"
    )


def resolve_tasks(names: list[str]) -> list[TaskSpec]:
    """``["all"]`` -> the whole registry; otherwise each name via :func:`get_task`, duplicates dropped."""
    if not names:
        raise UserError("--task: give at least one task name (or 'all')")
    out: dict[str, TaskSpec] = {}
    for name in names:
        chosen = all_tasks() if _normalise(str(name)) == "all" else [get_task(name)]
        for spec in chosen:
            out.setdefault(spec.name, spec)
    return list(out.values())

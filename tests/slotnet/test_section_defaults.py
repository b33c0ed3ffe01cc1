"""Code and YAML agree: every dataclass built by ``build_section`` reads only keys that its package's
defaults YAML has, and the defaults YAML builds it (so the YAML is the only home of the defaults)."""
from __future__ import annotations

import ast
import dataclasses
import importlib

import pytest
import yaml

from slotnet.errors import UserError
from slotnet.sections import build_section, section_keys
from tests.helpers.paths import REPO_ROOT

ROOT = REPO_ROOT
PACKAGES = ("slotnet", "datagen", "train", "slerp")


def _where(node: ast.expr) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def built_sections() -> list[tuple[str, str, str]]:
    """(module, class name, where) of every ``build_section(Class, ..., "where")`` call in the packages."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            tree = ast.parse(path.read_text(), str(path))
            for cls_node in [None, *(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef))]:
                body = tree if cls_node is None else cls_node
                for call in ast.walk(body):
                    if not (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "build_section"):
                        continue
                    if module == "slotnet.sections":
                        continue  # the definition's docstring example
                    first = call.args[0]
                    name = first.id if isinstance(first, ast.Name) else None
                    if name == "cls":
                        if cls_node is None:
                            continue  # found again with its enclosing class
                        name = cls_node.name
                    elif cls_node is not None:
                        continue  # counted at module level
                    where = _where(call.args[2]) if len(call.args) > 2 else None
                    if name and where is not None:  # a helper passing its own arguments on is covered below
                        found.append((module, name, where))
    return sorted(set(found))


SECTIONS = built_sections()


def section_classes() -> list[tuple[str, str]]:
    """(module, class name) of every dataclass with ``setting()`` fields in the packages."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if "setting(" not in path.read_text() or path.name == "sections.py":
                continue
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            for name, obj in vars(importlib.import_module(module)).items():
                if (isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == module
                        and any("rule" in f.metadata for f in dataclasses.fields(obj))):
                    found.append((module, name))
    return found


def _mappings(node: object, where: str = "") -> list[tuple[str, dict]]:
    if not isinstance(node, dict):
        return []
    out = [(where, node)]
    for key, value in node.items():
        out += _mappings(value, f"{where}.{key}" if where else key)
    return out


def _has(section: dict, key: str) -> bool:
    node: object = section
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def test_the_scan_finds_the_known_sections() -> None:
    names = {name for _, name, _ in SECTIONS}
    assert {"Augmentation", "TrainSettings", "DataSettings", "LossSettings", "BuildSettings"} <= names


@pytest.mark.parametrize(("module", "name", "where"), SECTIONS, ids=[f"{m}.{n}" for m, n, _ in SECTIONS])
def test_every_key_has_a_yaml_default_and_the_defaults_build(module: str, name: str, where: str) -> None:
    cls = getattr(importlib.import_module(module), name)
    defaults = yaml.safe_load((ROOT / module.split(".")[0] / "defaults.yaml").read_text())
    section = defaults
    for part in where.split(".") if where else []:
        section = section[part]
    for key in section_keys(cls):
        node = section
        for part in key.split("."):
            assert isinstance(node, dict) and part in node, f"{name}: {where}.{key} is not in the defaults YAML"
            node = node[part]
    build_section(cls, section, where)


@pytest.mark.parametrize(("module", "name"), section_classes(), ids=[f"{m}.{n}" for m, n in section_classes()])
def test_every_section_class_reads_a_section_of_its_defaults_yaml(module: str, name: str) -> None:
    """Also the dataclasses built through a helper: some mapping of the defaults YAML has all their keys and builds them."""
    cls = getattr(importlib.import_module(module), name)
    defaults = yaml.safe_load((ROOT / module.split(".")[0] / "defaults.yaml").read_text())
    keys = section_keys(cls)
    homes = [(where, section) for where, section in _mappings(defaults) if all(_has(section, key) for key in keys)]
    assert homes, f"{name}: no section of {module.split('.')[0]}/defaults.yaml has all of {keys}"
    errors = []
    for where, section in homes:
        try:
            build_section(cls, section, where)
            return
        except UserError as err:
            errors.append(str(err))
    pytest.fail(f"{name}: no section with its keys builds: {errors}")


@pytest.mark.parametrize("config", sorted(p.name for p in (ROOT / "configs").glob("*.yaml")))
def test_every_shipped_config_builds_its_sections(config: str) -> None:
    path = ROOT / "configs" / config
    if config.startswith("datagen"):
        from datagen.pipeline import validate_config
        from slotnet.config import load_config

        validate_config(load_config(ROOT / "datagen" / "defaults.yaml", path))
    else:
        from train.cli import load_train_config
        from train.settings import check_config

        assert check_config(load_train_config(path, ["data.train=shards"])).data.train == "shards"

"""Layered configs in the DINOv2 style: package defaults, then a YAML file, then dotted overrides.

    cfg = load_config(DEFAULTS_YAML, user_yaml, ["canvas.size=512", "removal.backend=opencv"])
    cfg.canvas.size  # -> 512

Rules (the contract for every CLI of this project):

* A YAML file may start from others: ``_base_: ../common.yaml`` (or a list), relative to the file;
  the bases are merged first, the file over them; a cycle is an error naming the file.

* Only keys present in the defaults may be set; an unknown key is a :class:`UserError` that names
  the key, where it came from, and the close matches.
* An override value is parsed as YAML (``true``, ``3``, ``1e-5``, ``[a, b]``) and must match the type
  of the default: bool is bool, int is int, float accepts int, str keeps the raw text, list is list.
  A default of ``null`` accepts any value; a default that is a mapping accepts a mapping (merged).
* The resolved config is a plain nested ``dict`` subclass with attribute access, JSON-serialisable,
  hashable with :func:`config_hash`, and saved next to outputs with :func:`save_config`.
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import json
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from slotnet.errors import UserError
from slotnet.fsutil import atomic_write_text


class Config(dict):
    """A nested dict with attribute access (``cfg.train.lr``)."""

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError as err:
            raise AttributeError(name) from err

    def __setattr__(self, name: str, value: Any) -> None:
        self[name] = value

    def __deepcopy__(self, memo: dict) -> "Config":
        return to_config(copy.deepcopy(dict(self), memo))

    def to_dict(self) -> dict:
        return json.loads(json.dumps(self))


def to_config(value: Any) -> Any:
    if isinstance(value, Mapping):
        return Config({k: to_config(v) for k, v in value.items()})
    if isinstance(value, list):
        return [to_config(v) for v in value]
    return value


def read_yaml(path: str | Path) -> dict:
    """Read a YAML mapping, with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"config file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise UserError(f"config file {path}: invalid YAML{where}: {getattr(err, 'problem', err)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"config file {path}: top level must be a mapping, got {type(data).__name__}")
    return data


def config_layers(path: str | Path, _chain: tuple[Path, ...] = ()) -> list[tuple[Path, dict]]:
    """The YAML mappings a config file stands for, in merge order: its ``_base_`` files, then itself.

    ``_base_`` (top level only) is a path or a list of paths, relative to the file that names
    it. Bases are merged in the order given, each under the file (a later layer wins), and may
    have bases of their own. A cycle, or a ``_base_`` that is not a path, is a :class:`UserError`
    naming the file.
    """
    path = Path(path)
    resolved = path.resolve()
    if resolved in _chain:
        names = " -> ".join(str(p) for p in (*_chain[_chain.index(resolved):], resolved))
        raise UserError(f"config file {path}: _base_ makes a cycle ({names})")
    data = read_yaml(path)
    if "_base_" not in data:
        return [(path, data)]
    base = data.pop("_base_")
    bases = base if isinstance(base, list) else [base]
    if not bases or not all(isinstance(b, str) and b.strip() for b in bases):
        raise UserError(f"config file {path}: _base_ must be a file path or a list of file paths, got {base!r}")
    layers: list[tuple[Path, dict]] = []
    for name in bases:
        base_path = Path(name).expanduser()
        if not base_path.is_absolute():
            base_path = path.parent / base_path
        if not base_path.is_file():
            raise UserError(f"config file {path}: _base_ {name} does not exist ({base_path})")
        layers.extend(config_layers(base_path, (*_chain, resolved)))
    layers.append((path, data))
    return layers


def _type_name(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def _coerce(key: str, default: Any, value: Any, raw: str | None, origin: str) -> Any:
    """Check ``value`` against the type of ``default``; return the value to store."""
    if default is None or value is None:
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            # YAML 1.1 reads "1e-5" (no dot) as a string; accept it as the float it obviously is.
            try:
                return float(value)
            except ValueError:
                pass
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
        if raw is not None and not isinstance(value, (dict, list)):
            return raw  # keep the user's text as given: output_dir=007 stays "007"
    elif isinstance(default, list):
        if isinstance(value, list):
            return value
        if isinstance(value, str) and raw is not None:
            return [v.strip() for v in value.split(",") if v.strip()]
    elif isinstance(default, dict):
        if isinstance(value, dict):
            return value
    else:
        return value
    raise UserError(
        f"{origin}: {key} must be {_type_name(default)} (default {default!r}), got {_type_name(value)} {value!r}"
    )


def _all_keys(tree: Mapping, prefix: str = "") -> list[str]:
    keys: list[str] = []
    for k, v in tree.items():
        full = f"{prefix}{k}"
        keys.append(full)
        if isinstance(v, Mapping):
            keys.extend(_all_keys(v, full + "."))
    return keys


def _unknown(key: str, root: Mapping, origin: str) -> UserError:
    close = difflib.get_close_matches(key, _all_keys(root), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return UserError(f"{origin}: unknown config key {key!r}{hint}")


def set_dotted(cfg: dict, key: str, value: Any, origin: str, raw: str | None = None) -> None:
    """Set ``a.b.c`` in ``cfg``; the key must already exist and the type must match."""
    parts = key.split(".")
    node: Any = cfg
    for part in parts[:-1]:
        if not isinstance(node, dict) or part not in node or not isinstance(node[part], dict):
            raise _unknown(key, cfg, origin)
        node = node[part]
    leaf = parts[-1]
    if not isinstance(node, dict) or leaf not in node:
        raise _unknown(key, cfg, origin)
    default = node[leaf]
    if isinstance(default, dict) and isinstance(value, dict):
        merge_into(default, value, origin, prefix=key + ".", root=cfg)
        return
    node[leaf] = _coerce(key, default, value, raw, origin)


def merge_into(base: dict, update: Mapping, origin: str, prefix: str = "", root: dict | None = None) -> None:
    """Recursively merge ``update`` into ``base`` with the same strictness as overrides."""
    root = base if root is None else root
    for k, v in update.items():
        set_dotted(root, f"{prefix}{k}", v, origin)


def parse_override(text: str) -> tuple[str, Any, str]:
    if "=" not in text:
        raise UserError(f"override {text!r} must look like key=value (for example canvas.size=512)")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise UserError(f"override {text!r} has an empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key, value, raw


def load_config(
    defaults: str | Path | Mapping,
    config_file: str | Path | None = None,
    overrides: Iterable[str] = (),
) -> Config:
    """Resolve defaults <- YAML file (after its ``_base_`` files) <- dotted ``key=value`` overrides into a :class:`Config`."""
    cfg = copy.deepcopy(dict(defaults)) if isinstance(defaults, Mapping) else read_yaml(defaults)
    if config_file is not None:
        for path, layer in config_layers(config_file):
            merge_into(cfg, layer, origin=f"config file {path}")
    for text in overrides:
        key, value, raw = parse_override(text)
        set_dotted(cfg, key, value, origin=f"override {text!r}", raw=raw)
    return to_config(cfg)


def get_dotted(cfg: Mapping, key: str, default: Any = None) -> Any:
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return default
        node = node[part]
    return node


def get_setting(cfg: Any, key: str, default: Any) -> Any:
    """``get_dotted``, but a missing or null value gives ``default`` (backends built from a partial config)."""
    value = get_dotted(cfg, key) if isinstance(cfg, Mapping) else None
    return default if value is None else value


def canonical_json(cfg: Any) -> str:
    return json.dumps(cfg, sort_keys=True, separators=(",", ":"), default=str)


def config_hash(cfg: Any) -> str:
    """A stable sha256 of a config (key order does not matter)."""
    return hashlib.sha256(canonical_json(cfg).encode()).hexdigest()


def save_config(cfg: Mapping, path: str | Path) -> None:
    """Write the resolved config as YAML (what was actually run), atomically."""
    atomic_write_text(path, yaml.safe_dump(json.loads(json.dumps(cfg, default=str)), sort_keys=False))

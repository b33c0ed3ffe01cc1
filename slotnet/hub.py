"""The one model-reference resolver of every package: a local path, or a Hugging Face hub id.

A reference (``--checkpoint``, ``--from-sam``, ``--sam``, ``model.init_from``, ``removal.model``,
``slots.model`` ...) is

* a local file or folder (``~`` expanded), used as it is; or
* a hub id ``org/name`` with an optional ``@revision`` (a branch, tag or commit), e.g.
  ``facebook/sam-vit-base`` or ``facebook/sam-vit-base@main``.

A hub id goes through ``huggingface_hub.snapshot_download`` like a transformers or diffusers
``from_pretrained`` does: it downloads when online, reuses the cache (``HF_HOME``,
``HF_HUB_CACHE``), and with ``HF_HUB_OFFLINE=1`` only the cache is read. Every loader then reads
the returned local snapshot folder, so the network is touched in this module only.

:func:`resolve_cached` never touches the network: backends chosen by ``auto`` use it in
``available()``, so ``auto`` picks a learned backend only when its weights are already local.
:func:`resolve` (an explicitly requested model) may download. Both name the config key or option
in their one-line :class:`~slotnet.errors.UserError`.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from slotnet.errors import UserError

_HUB_ID = re.compile(r"^(?P<repo>[A-Za-z0-9][A-Za-z0-9_.\-]*/[A-Za-z0-9][A-Za-z0-9_.\-]*)(?:@(?P<revision>[^\s@]+))?$")
_TRUE = {"1", "ON", "YES", "TRUE"}
# Files of other frameworks that no loader here reads (a snapshot download skips them).
IGNORE_PATTERNS = ("*.msgpack", "*.h5", "*.onnx", "*.onnx_data", "*.tflite", "*.ot", "flax_model*", "tf_model*",
                   "rust_model*", "coreml/*", "*.mlpackage/*")


@dataclass(frozen=True)
class HubId:
    """A parsed hub reference: ``repo_id`` (``org/name``) and ``revision`` (None = the default branch)."""

    repo_id: str
    revision: str | None = None

    def __str__(self) -> str:
        return self.repo_id + (f"@{self.revision}" if self.revision else "")


def parse_hub_id(ref: str) -> HubId | None:
    """``"org/name@rev"`` -> :class:`HubId`; None when ``ref`` is not shaped like a hub id."""
    match = _HUB_ID.match(str(ref).strip())
    return HubId(match["repo"], match["revision"]) if match else None


def offline() -> bool:
    """True when ``HF_HUB_OFFLINE`` is set now (read at each call: huggingface_hub reads it at import only)."""
    if "HF_HUB_OFFLINE" in os.environ:
        return os.environ["HF_HUB_OFFLINE"].strip().upper() in _TRUE
    from huggingface_hub import constants

    return bool(constants.HF_HUB_OFFLINE)


def cache_dir() -> str | None:
    """The hub cache of this process's environment now: ``HF_HUB_CACHE``, else ``HF_HOME/hub``, else the default."""
    if os.environ.get("HF_HUB_CACHE"):
        return os.environ["HF_HUB_CACHE"]
    if os.environ.get("HF_HOME"):
        return str(Path(os.environ["HF_HOME"]) / "hub")
    return None


def _is_unset(ref: Any) -> bool:
    return ref is None or str(ref).strip() == ""


def _snapshot(hub_id: HubId, local_only: bool) -> str:
    from huggingface_hub import snapshot_download

    return snapshot_download(hub_id.repo_id, revision=hub_id.revision, cache_dir=cache_dir(),
                             local_files_only=local_only, ignore_patterns=list(IGNORE_PATTERNS))


def resolve_cached(ref: Any) -> tuple[str | None, str]:
    """``(local path, how)`` WITHOUT network access; ``(None, why)`` when the weights are not local.

    Cheap (a stat or a cache lookup): backends call it in ``available()``.
    """
    if _is_unset(ref):
        return None, "is not set"
    path = Path(str(ref)).expanduser()
    if path.exists():
        return str(path.resolve()), f"local path {path}"
    hub_id = parse_hub_id(str(ref))
    if hub_id is None:
        return None, f"{ref!r} does not exist and is not a hub id (org/name[@revision])"
    try:
        snapshot = _snapshot(hub_id, local_only=True)
    except Exception:  # any miss (not cached, a missing revision) means "not local"
        return None, f"hub id {hub_id} is not in the local Hugging Face cache"
    return snapshot, f"hub id {hub_id} (local cache)"


def can_fetch(ref: Any) -> tuple[bool, str]:
    """``(ok, how)`` for an explicitly requested model: local, cached, or a hub id that may be downloaded now."""
    path, how = resolve_cached(ref)
    if path is not None:
        return True, how
    hub_id = None if _is_unset(ref) else parse_hub_id(str(ref))
    if hub_id is None:
        return False, how
    if offline():
        return False, f"{how} and HF_HUB_OFFLINE=1"
    return True, f"hub id {hub_id} (downloaded on first use)"


def resolve(ref: Any, key: str) -> str:
    """A local path for the reference ``ref`` of config key / option ``key``; a hub id is downloaded if needed.

    :class:`UserError` naming ``key`` when the path does not exist, or the hub id cannot be had
    (not in the cache while offline, unknown repository or revision, no network).
    """
    if _is_unset(ref):
        raise UserError(f"{key} is not set")
    path = Path(str(ref)).expanduser()
    if path.exists():
        return str(path.resolve())
    hub_id = parse_hub_id(str(ref))
    if hub_id is None:
        raise UserError(f"{key} {ref}: does not exist (and is not a hub id org/name[@revision])")
    cached, _ = resolve_cached(ref)
    if cached is not None:
        return cached
    if offline():
        raise UserError(f"{key} {hub_id}: not a local path, and not in the Hugging Face cache {cache_dir() or '(default)'} "
                        "while HF_HUB_OFFLINE=1 (download it online first, or give a local folder)")
    try:
        return _snapshot(hub_id, local_only=False)
    except Exception as err:  # huggingface_hub's HTTP / repository / revision / connection errors
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise UserError(f"{key} {hub_id}: cannot be downloaded from the Hugging Face hub ({type(err).__name__}: {first})") from None


def check_refs(refs: Mapping[str, Any], context: Mapping[str, Any] | None = None) -> tuple[bool, str]:
    """``available()`` helper: ``({"removal.model": ref, ...}, context)`` -> (ok, one-line reason).

    Under ``auto`` every model must be local (:func:`resolve_cached`); for a backend named
    explicitly (``context["requested"]``, set by :class:`~slotnet.registry.BackendRegistry`) a hub id
    that can be downloaded now counts too (:func:`can_fetch`).
    """
    explicit = bool((context or {}).get("requested"))
    found = []
    for key, ref in refs.items():
        if explicit:
            ok, how = can_fetch(ref)
        else:
            path, how = resolve_cached(ref)
            ok = path is not None
        if not ok:
            return False, f"{key} {how}" if how == "is not set" else f"{key}: {how}"
        found.append(f"{key}={ref}")
    return True, ("models resolve (" if explicit else "models resolve locally (") + ", ".join(found) + ")"

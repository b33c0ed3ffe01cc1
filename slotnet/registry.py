"""A registry of named backends for one pipeline stage, with lazily imported modules.

Each backend lives in its own module, which defines ``BACKEND`` (a class) with::

    name: ClassVar[str]                 # "opencv", "sdxl", ...
    priority: ClassVar[int]             # ``auto`` takes the highest-priority available backend
    auto: ClassVar[bool] = True         # False: never chosen by ``auto`` (only when named)

    @classmethod
    def available(cls, cfg, context) -> tuple[bool, str]:
        # Cheap: look at config paths and importable packages, never load a model.
        # The reason says why (it is logged, and shown by ``datagen backends``).
        # context["requested"] is True when the backend was named (not chosen by ``auto``).

    def __init__(self, cfg): ...        # loads models once per process

Modules are imported only when a backend is asked for, so heavy dependencies (diffusers,
transformers) are not imported by ``--help`` or by classical-only runs. A module that fails to
import makes its backend unavailable with the import error as the reason.
"""
from __future__ import annotations

import difflib
import importlib
from dataclasses import dataclass
from typing import Any, Mapping

from slotnet.errors import UserError


@dataclass(frozen=True)
class BackendStatus:
    name: str
    available: bool
    reason: str
    priority: int
    auto: bool


class BackendRegistry:
    """Backends of one stage: ``{"opencv": "datagen.removal.opencv", ...}``."""

    def __init__(self, stage: str, modules: Mapping[str, str]) -> None:
        self.stage = stage
        self.modules = dict(modules)

    def names(self) -> list[str]:
        return sorted(self.modules)

    def _check_name(self, name: str) -> None:
        if name not in self.modules:
            close = difflib.get_close_matches(name, self.names(), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UserError(f"unknown {self.stage}.backend {name!r} (choices: auto, {', '.join(self.names())}){hint}")

    def backend_class(self, name: str) -> type:
        """Import and return the backend class; ImportError if its module cannot be imported."""
        self._check_name(name)
        module = importlib.import_module(self.modules[name])
        return module.BACKEND

    def status(self, name: str, cfg: Any, context: Mapping[str, Any] | None = None) -> BackendStatus:
        try:
            cls = self.backend_class(name)
        except ImportError as err:
            return BackendStatus(name, False, f"cannot import {self.modules[name]}: {err}", -1, False)
        ok, reason = cls.available(cfg, dict(context or {}))
        return BackendStatus(name, bool(ok), reason, int(getattr(cls, "priority", 0)), bool(getattr(cls, "auto", True)))

    def statuses(self, cfg: Any, context: Mapping[str, Any] | None = None) -> list[BackendStatus]:
        return [self.status(n, cfg, context) for n in self.names()]

    def resolve(self, requested: str, cfg: Any, context: Mapping[str, Any] | None = None) -> tuple[str, str]:
        """Resolve ``requested`` ("auto" or a name) to a backend name and a one-line reason.

        A named backend that cannot run here is a :class:`UserError` carrying its reason.
        """
        if requested != "auto":  # a named backend may download its models (slotnet.hub.check_refs)
            st = self.status(requested, cfg, {**(context or {}), "requested": True})
            if not st.available:
                raise UserError(f"{self.stage}.backend={requested} cannot run here: {st.reason}")
            return requested, f"{self.stage}: {requested} (requested)"
        candidates = [s for s in self.statuses(cfg, context) if s.auto]
        usable = sorted((s for s in candidates if s.available), key=lambda s: -s.priority)
        if not usable:
            why = "; ".join(f"{s.name}: {s.reason}" for s in candidates)
            raise UserError(f"{self.stage}.backend=auto: no backend can run here ({why})")
        best = usable[0]
        skipped = [s for s in candidates if not s.available and s.priority > best.priority]
        because = "; ".join(f"{s.name} unavailable: {s.reason}" for s in skipped)
        return best.name, f"{self.stage}: auto -> {best.name} ({because or best.reason})"

    def create(self, name: str, cfg: Any) -> Any:
        return self.backend_class(name)(cfg)

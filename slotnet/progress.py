"""The one progress-bar helper of the long commands (``slotnet evaluate``, training, ``slerp evaluate``).

    bar = progress_bar(total=n, desc="evaluate", unit="pair", enabled=not quiet)
    bar.update(len(batch)); bar.close()
    for scene in progress_bar(len(scenes), "slerp evaluate", "scene", iterable=scenes): ...

A tqdm bar on stderr with rate and ETA (``total=None`` when the count is not known: rate only).
``enabled=False`` (``--quiet``, a non-main process) gives a bar that prints nothing, so callers never
branch on it. stdout stays for results.
"""
from __future__ import annotations

import sys
from typing import Any, Iterable


def progress_bar(total: int | None, desc: str, unit: str, enabled: bool = True, initial: int = 0,
                 iterable: Iterable[Any] | None = None) -> Any:
    """A started tqdm bar (or a silent one when not ``enabled``); ``initial`` for resumed work.

    With ``iterable`` the bar is also an iterator over it, advancing by one per item.
    """
    from tqdm import tqdm

    return tqdm(iterable, total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                disable=not enabled, mininterval=0.5, smoothing=0.1, leave=True)

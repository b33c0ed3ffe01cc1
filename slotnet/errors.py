"""User-facing errors.

Every problem caused by the user's input (a bad file, field, key or argument) is raised as a
:class:`UserError`. The CLIs catch it, print its one-line message and exit with code 2, so a user
never sees a traceback from deep inside cv2, torch or webdataset.
"""
from __future__ import annotations

import functools
import sys
from typing import Callable, ParamSpec

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130

P = ParamSpec("P")


class UserError(Exception):
    """An error in the user's input. ``str(err)`` is one line that names the file and the field."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class SampleError(UserError):
    """One bad data item (sample, source image, annotation). Batch jobs skip and count these."""


def cli_entry(func: Callable[P, int | None]) -> Callable[P, int]:
    """Wrap a CLI ``main`` so a :class:`UserError` becomes ``error: ...`` on stderr and exit code 2.

    Usage errors of argparse get the same one-line form from :class:`slotnet.cli_common.OneLineParser`.
    """

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> int:
        try:
            return int(func(*args, **kwargs) or 0)
        except UserError as err:
            print(f"error: {err}", file=sys.stderr)
            return EXIT_USER_ERROR
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED

    return wrapper

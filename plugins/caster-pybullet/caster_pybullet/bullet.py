"""PyBullet, used without its native chatter on standard output.

PyBullet's EGL renderer plugin prints the GL driver to stdout when it loads, renders its first
image and closes. Those lines come from C ``printf`` and would mix with what a command prints
on stdout (JSON lines, for one), so :func:`quiet_stdout` sends them to the null device while
those calls run. (The build-time line pybullet prints when imported goes to stderr.)
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

import pybullet as pb


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send file descriptor 1 to the null device for the duration (Python's stdout is flushed first)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no usable descriptor 1: nothing to protect
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                os.dup2(saved, 1)
    finally:
        os.close(saved)



__all__ = ["pb", "quiet_stdout"]

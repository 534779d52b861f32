"""PyBullet's C core prints banners ("pybullet build time" on stderr, "argv[0]=" on stdout) straight to the
process's file descriptors; this keeps them out of the CLI's output by pointing fds 1 and 2 at /dev/null
for the duration of an import or a connect. The env modules import PyBullet from here
(``from tpil.envs._quiet import pybullet as p``), so its first import prints nothing."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from typing import TextIO


@contextmanager
def _fd_silenced(stream: TextIO) -> Iterator[None]:
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):  # no real descriptor (some test runners)
        yield
        return
    stream.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


@contextmanager
def c_stdout_silenced() -> Iterator[None]:
    with ExitStack() as stack:
        stack.enter_context(_fd_silenced(sys.stdout))
        stack.enter_context(_fd_silenced(sys.stderr))
        yield


with c_stdout_silenced():
    import pybullet  # noqa: E402  (its first import prints a banner)
    from pybullet_utils import bullet_client  # noqa: E402

__all__ = ["bullet_client", "c_stdout_silenced", "pybullet"]

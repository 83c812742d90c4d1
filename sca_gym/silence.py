"""Silencing C libraries that print to the process's stdout/stderr (PyBullet's URDF
importer writes hundreds of lines per model load)."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def silenced(stderr: bool = True):
    """Redirect file descriptors 1 (and 2) to /dev/null inside the block."""
    fds = [1, 2] if stderr else [1]
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)

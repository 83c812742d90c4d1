"""Where a result came from: the code version stamped into manifests and model cards."""

from __future__ import annotations

import os
import subprocess
from functools import cache


@cache
def code_version() -> str:
    """``sca-gym <version>``, plus the git commit (and ``-dirty``) when run from a
    checkout."""
    from ._version import __version__

    version = f"sca-gym {__version__}"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(["git", "-C", root, "rev-parse", "--short=12", "HEAD"],
                                capture_output=True, text=True, timeout=5, check=True)
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--", "sca_gym"],
                               capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version} ({commit.stdout.strip()}{'-dirty' if dirty.stdout.strip() else ''})"

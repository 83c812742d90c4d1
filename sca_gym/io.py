"""Small file helpers: every result file is written atomically."""

from __future__ import annotations

import json
import os


def write_json(data: dict, path: str) -> None:
    """Write ``data`` as indented JSON: a temporary file, then a rename, so a reader
    never sees a half-written file."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1)
        fh.write("\n")
    os.replace(tmp, path)

"""Small file helpers: every result file is written atomically."""

from __future__ import annotations

import json
import os


def write_text(text: str, path: str) -> None:
    """Write ``text`` to ``path``: a temporary file, then a rename, so a reader never
    sees a half-written file."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def write_json(data: dict, path: str) -> None:
    """Write ``data`` as indented JSON, atomically."""
    write_text(json.dumps(data, indent=1) + "\n", path)

"""Small file helpers: every result file is written atomically, npz files are read
back with their checksums verified."""

from __future__ import annotations

import json
import os
import zipfile
import zlib

import numpy as np


def _tmp(path: str) -> str:
    return f"{path}.{os.getpid()}.tmp"


def write_text(text: str, path: str) -> None:
    """Write ``text`` to ``path``: a temporary file, then a rename, so a reader never
    sees a half-written file."""
    tmp = _tmp(path)
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def read_json(path: str, remedy: str) -> dict | None:
    """The JSON object in ``path``, None when the file does not exist; ValueError with
    ``remedy`` (what to do) when it exists but cannot be read."""
    if not os.path.exists(path):
        return None
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} cannot be read ({exc}); {remedy}") from exc


def write_json(data: dict, path: str) -> None:
    """Write ``data`` as indented JSON, atomically."""
    write_text(json.dumps(data, indent=1) + "\n", path)


def write_npz(path: str, compressed: bool = False, sync: bool = False,
              **arrays: np.ndarray) -> None:
    """Write ``arrays`` as an npz file atomically (no pickles); ``sync`` flushes it to
    disk before the rename, so a crash leaves the old file or the whole new one."""
    tmp = _tmp(path)
    with open(tmp, "wb") as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)
        if sync:
            fh.flush()
            os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_npz(path: str) -> dict[str, np.ndarray]:
    """All arrays of an npz file (no pickles), after checking every member's CRC;
    ValueError says what is wrong with a truncated or corrupt file."""
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
        if bad is not None:
            raise ValueError(f"checksum mismatch in {bad}")
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    # zlib.error: bytes flipped inside a compressed member can break the deflate stream
    # before its CRC is checked
    except (OSError, zipfile.BadZipFile, EOFError, KeyError, zlib.error) as exc:
        raise ValueError(f"unreadable ({exc})") from exc


def save_figure(fig, path: str, dpi: int = 120, **kwargs) -> str:
    """Write a matplotlib figure to ``path`` (creating its folder) and close it."""
    import matplotlib.pyplot as plt

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=dpi, **kwargs)
    plt.close(fig)
    return path

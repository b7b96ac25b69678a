"""Writing files so that a crash never leaves a half-written one."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_atomically(path: Path, text: str) -> Path:
    """Writes ``text`` to ``path`` through a temporary file beside it and a rename, making
    the folder if needed: a reader sees the old file or the new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def unwritable(path: Path, folder: bool = False) -> str | None:
    """Why ``path`` (a file, or a folder when ``folder``) cannot be written, or None: tried
    before long work, so that what it learns is not lost at the end. An existing file is
    opened for appending (nothing written); otherwise a temporary file is made and removed
    in the nearest folder that exists, so that the check leaves nothing behind."""
    path = Path(path)
    try:
        if path.exists() and not folder:
            os.close(os.open(path, os.O_WRONLY | os.O_APPEND))
            return None
        here = path if folder and path.is_dir() else next(p for p in path.parents if p.exists())
        fd, probe = tempfile.mkstemp(dir=here, prefix=".pps_drake_probe_")
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        return f"cannot be written: {e.strerror or e} ({e.filename or path})"
    return None

"""A graph build's checkpoint (``--out``'s ``.partial``): every finished item, one committed
sqlite row each, and the build's identity, so that an interrupted build resumes where it
stopped and a resume with other settings is refused."""

from __future__ import annotations

import contextlib
import io
import json
import sqlite3
from pathlib import Path

import numpy as np

from pps_drake.workcell.scenario_checks import changed_keys


class BuildError(RuntimeError):
    """A build that cannot start or resume; the message says what to do."""


def _pack(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{k: v for k, v in arrays.items() if v is not None})
    return buffer.getvalue()


def _unpack(blob: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(blob)) as data:
        return {k: data[k] for k in data.files}


class Checkpoint:
    """Finished items of a build, one committed row each."""

    def __init__(self, path: Path):
        self.path = path
        with self._readable():
            self._db = sqlite3.connect(path)
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self._db.execute(
                "CREATE TABLE IF NOT EXISTS items (stage TEXT, idx INTEGER, blob BLOB, "
                "PRIMARY KEY (stage, idx))"
            )
            self._db.commit()
            self._db.execute("SELECT count(*) FROM items").fetchone()  # reads every page

    @contextlib.contextmanager
    def _readable(self):
        """A checkpoint sqlite cannot read (truncated, overwritten) is a BuildError that
        says what to do, not a traceback."""
        try:
            yield
        except (sqlite3.DatabaseError, ValueError, OSError) as e:
            raise BuildError(
                f"{self.path}: not a readable build checkpoint ({e}); delete it and build "
                "again without --resume"
            ) from None

    def meta(self, key: str) -> str | None:
        with self._readable():
            row = self._db.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
        return row[0] if row else None

    def set_meta(self, key: str, value: str) -> None:
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))
        self._db.commit()

    def done(self, stage: str) -> set[int]:
        with self._readable():
            rows = self._db.execute("SELECT idx FROM items WHERE stage=?", (stage,))
            return {r[0] for r in rows}

    def get(self, stage: str, idx: int) -> dict[str, np.ndarray]:
        with self._readable():
            row = self._db.execute(
                "SELECT blob FROM items WHERE stage=? AND idx=?", (stage, idx)
            ).fetchone()
            return _unpack(row[0])

    def put(self, stage: str, idx: int, **arrays) -> None:
        self._db.execute(
            "INSERT OR REPLACE INTO items VALUES (?, ?, ?)", (stage, idx, _pack(**arrays))
        )
        self._db.commit()

    def close(self) -> None:
        self._db.close()


def open_checkpoint(out: Path, resume: bool, identity: dict) -> Checkpoint:
    partial = out.with_name(out.name + ".partial")
    if partial.exists() and not resume:
        raise BuildError(
            f"{partial} holds an interrupted build of {out}: pass --resume to finish it with "
            "the same settings (a build that stopped on an error meets it again: mend its "
            "cause first), or delete it to start over"
        )
    if out.is_dir():
        raise BuildError(f"{out} is a directory; --out names the graph file (.h5) to write")
    if out.exists() and not partial.exists():
        raise BuildError(f"{out} already exists; remove it or choose another --out")
    checkpoint = Checkpoint(partial)
    stored = checkpoint.meta("identity")
    if stored is None:
        checkpoint.set_meta("identity", json.dumps(identity, sort_keys=True))
    else:
        previous = json.loads(stored)
        changed = [
            f"'{key}' was {before!r}, now {now!r}"
            for k in identity
            for key, before, now in changed_keys(previous.get(k), identity[k], k)
        ]
        if changed:
            checkpoint.close()
            raise BuildError(
                f"{partial} was started with other settings: {'; '.join(changed[:5])}; resume "
                "with the settings it was started with, or delete it to start over"
            )
    return checkpoint

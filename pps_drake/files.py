"""Writing files so that a crash never leaves a half-written one, and locks that keep two
runs from writing one folder or file at once."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple


def write_atomically(path: Path, text: str) -> Path:
    """Writes ``text`` to ``path`` through a temporary file beside it and a rename, making
    the folder if needed: a reader sees the old file or the new one, never a part. A
    ``path`` that is a symbolic link is written through: the link is kept and its target
    replaced. Returns ``path`` as given."""
    given = path = Path(path)
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    with replaced_atomically(path) as tmp:
        tmp.write_text(text)
    return given


@contextlib.contextmanager
def replaced_atomically(path: Path) -> Iterator[Path]:
    """A new temporary file beside ``path`` (``temporary_beside``) for the ``with`` block to
    write; on leaving it, renamed over ``path``, or removed if the block failed."""
    tmp = temporary_beside(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def temporary_beside(path: Path) -> Path:
    """A new, empty file beside ``path`` to write it through (``NAME.XXXXXXXX.tmp``, made
    with the permissions a new file gets here): a name no other file has, so that a user's
    own ``NAME.tmp`` is never written over."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.", suffix=".tmp")
    os.close(fd)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp's 0600 would make the file the user's alone
    return Path(tmp)


def unwritable(path: Path, folder: bool = False) -> str | None:
    """Why ``path`` (a file, or a folder when ``folder``) cannot be written, or None: tried
    before long work, so that what it learns is not lost at the end. An existing file is
    opened for appending (nothing written); otherwise a temporary file is made and removed
    in the nearest folder that exists, so that the check leaves nothing behind. A FIFO or a
    device is no file to write (an atomic write would replace it), and is never opened."""
    path = Path(path)
    try:
        if path.exists() and not folder:
            kind = _special(path)
            if kind:  # written by a rename, which would replace it; a FIFO would block
                return f"is a {kind}, not a file it can write ({path})"
            os.close(os.open(path, os.O_WRONLY | os.O_APPEND | os.O_NONBLOCK))
            return None
        here = path if folder and path.is_dir() else next(p for p in path.parents if p.exists())
        fd, probe = tempfile.mkstemp(dir=here, prefix=".pps_drake_probe_")
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        return f"cannot be written: {e.strerror or e} ({e.filename or path})"
    return None


def _special(path: Path) -> str | None:
    """What ``path`` is if it is neither a regular file nor a folder (a FIFO, a device)."""
    mode = os.stat(path).st_mode
    for test, kind in (
        (stat.S_ISFIFO, "FIFO"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISSOCK, "socket"),
    ):
        if test(mode):
            return kind
    return None


@contextlib.contextmanager
def hold_lock(lock: Path, refusal: Callable[[str], Exception], wait: str) -> Iterator[Path]:
    """Holds the lock file ``lock`` (an exclusive ``fcntl.flock``) for the ``with`` block,
    or raises ``refusal(why)`` at once when another process holds it (``why`` names it,
    then says ``wait``, what to do) or the lock file cannot be made (``why`` says why).
    The operating system releases the lock when the process ends, however it ends, so a
    killed run leaves no stale lock. Folders made to hold the lock file, and the file,
    are removed again on release (a folder only if it is then empty), so a run refused
    later leaves nothing behind. The lock is not inherited across ``exec``."""
    lock = Path(lock)
    made = []
    for folder in reversed([lock.parent, *lock.parent.parents]):
        if not folder.exists():
            try:
                folder.mkdir()
            except FileExistsError:
                continue
            except OSError as e:
                _remove_empty(made)
                why = f"cannot make {folder} for its lock file: {e.strerror or e}"
                raise refusal(why) from None
            made.append(folder)
    try:
        fd = _acquire(lock)
    except OSError as e:
        _remove_empty(made)
        name = str(lock)
        if len(name) > 80:  # a name too long to hold: its start and its length
            name = f"{name[:80]}... ({len(name)} characters)"
        why = f"cannot make its lock file {name}: {e.strerror or e}"
        if e.errno == errno.ENAMETOOLONG:
            why += "; use a shorter name"
        raise refusal(why) from None
    if isinstance(fd, Refused):
        _remove_empty(made)
        raise refusal(f"{fd.why}; {wait}" if fd.held else fd.why)
    try:
        yield lock
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)  # while still held: a process that meets it next makes a new one
        os.close(fd)
        _remove_empty(made)


class Refused(NamedTuple):
    """Why ``_acquire`` did not take a lock: ``held`` by another run, or not a lock at all."""

    why: str
    held: bool


def _acquire(lock: Path) -> int | Refused:
    """The open, locked descriptor of ``lock`` (the holder's process id written in it), or
    why it was not taken."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip()
            os.close(fd)
            process = f"process {holder}" if holder.isdigit() else "another process"
            return Refused(f"another pps-drake run ({process}) is using it (lock {lock})", True)
        except BaseException:
            os.close(fd)
            raise
        # The holder before may have removed the file between our open and our lock: the
        # lock counts only on the file that is at the path now.
        try:
            now = os.stat(lock)
        except FileNotFoundError:
            os.close(fd)
            continue
        mine = os.fstat(fd)
        if (mine.st_dev, mine.st_ino) != (now.st_dev, now.st_ino):
            os.close(fd)
            continue
        held_before = os.read(fd, 64)
        if held_before.strip() and not held_before.strip().isdigit():
            os.close(fd)  # a file of the user's where the lock goes: not written, not removed
            why = f"{lock} is there and is no pps-drake lock (it holds other text); move it away"
            return Refused(why, False)
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, f"{os.getpid()}\n".encode())
        return fd


def _remove_empty(folders: list[Path]) -> None:
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            return

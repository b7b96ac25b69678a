"""What every command shares: its parser's form (defaults shown in ``--help``, ``-v`` and
``-q``), the argument types, and the checks of the paths it writes."""

from __future__ import annotations

import argparse
import errno
import logging
import math
import os
import sys
from pathlib import Path

log = logging.getLogger(__name__)


class UsageError(ValueError):
    """A command given what it cannot use (a file where a folder belongs, ...)."""


class HelpFormatter(argparse.HelpFormatter):
    """``--help`` names each option's default where its own words do not."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if "default" in text or default in (None, False, argparse.SUPPRESS) or not text:
            return text
        if isinstance(default, list):
            default = ",".join(map(str, default))
        return f"{text} (default {default})"


class Parser(argparse.ArgumentParser):
    """argparse's parser, but ``--help`` and ``--version`` that cannot be written to stdout
    (a full disk, a closed pipe) raise the OSError, which argparse would ignore, exiting 0
    with nothing written; ``cli.main`` says it as it says any other output that failed.
    A usage error is one line, as the commands' own errors are, ending in a pointer to
    ``--help`` (argparse would print the whole usage block first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} ({self.prog} --help lists its options)\n")

    def _print_message(self, message: str, file=None) -> None:
        if message and file is sys.stdout:
            file.write(message)
            file.flush()  # a full disk shows here, not when Python exits
        else:
            super()._print_message(message, file)


def verbosity() -> argparse.ArgumentParser:
    """``-v`` and ``-q``, accepted before the command or after it."""
    common = argparse.ArgumentParser(add_help=False)
    group = common.add_mutually_exclusive_group()
    group.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
        help="say more (a build's time per stage)",
    )  # fmt: skip
    group.add_argument(
        "-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
        help="say only warnings and errors; no progress bars",
    )  # fmt: skip
    return common


def add_command(commands, name: str, **kwargs) -> argparse.ArgumentParser:
    """A command's parser, in the common form."""
    return commands.add_parser(name, formatter_class=HelpFormatter, parents=[verbosity()], **kwargs)


def named_path(path: str, flag: str, what: str) -> Path:
    """``path`` as a Path, refused when empty (an unset shell variable), which would
    otherwise mean the working folder; ``what`` says what to name instead."""
    if not str(path).strip():
        raise UsageError(f"{flag} is empty: name the {what}")
    try:
        Path(path).resolve()
    except (RuntimeError, OSError) as e:  # Python 3.12 raises RuntimeError for a loop
        if isinstance(e, OSError) and e.errno != errno.ELOOP:
            raise
        raise UsageError(
            f"{flag} {path}: its symbolic links lead round in a loop; name the {what}"
        ) from None
    parts = Path(path).parts
    for i, part in enumerate(parts):
        above = Path(*parts[:i]) if i else Path(".")
        if part == ".." and not above.is_dir():
            # Read, the path is missing (no such folder); written, the folder is made and
            # '..' leads out of it to a file that may well exist: two files under one name.
            raise UsageError(
                f"{flag} {path}: goes up ('..') out of {above}, which does not exist; name the "
                f"{what} without it"
            )
    return Path(path)


def output_folder(path: str, flag: str = "--out") -> Path:
    """``path`` as a folder to write into: not a file, nor inside one."""
    path = named_path(path, flag, "folder to write")
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path}: is a file; expected a folder to write into")
    _no_file_above(path, flag)
    _can_write(path, flag, folder=True)
    return path


def output_file(path: str, flag: str, suffix: str | None = None, links: bool = False) -> Path:
    """``path`` as a file to write: not a folder, nor inside a file; ``suffix`` its type;
    not a link to another file (symbolic or hard) unless ``links``."""
    path = named_path(path, flag, "file to write")
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a folder; expected a file name")
    if suffix and path.suffix.lower() != suffix:
        raise UsageError(f"{flag} {path}: expected a {suffix} file name")
    if not links and (path.is_symlink() or (path.is_file() and path.stat().st_nlink > 1)):
        raise UsageError(
            f"{flag} {path}: is a link to another file, whose contents writing it would "
            "replace; name a new file"
        )
    _no_file_above(path, flag)
    _can_write(path, flag)
    return path


def _can_write(path: Path, flag: str, folder: bool = False) -> None:
    from pps_drake.files import unwritable

    why = unwritable(path, folder)
    if why:
        raise UsageError(f"{flag} {path}: {why}")


def _no_file_above(path: Path, flag: str) -> None:
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{flag} {path}: {parent} is a file, not a folder")
            return


def positive_float(unit: str):
    """An argparse type: a finite number above 0 (of ``unit``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"expected a positive number of {unit}, got {text}")
        return value

    return parse


def whole(least: int, what: str, most: int | None = None):
    """An argparse type: a whole number of at least ``least`` (and at most ``most``)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = least - 1
        if value < least or (most is not None and value > most):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


MOST_TRIALS = 10**6  # a count beyond this is a typo: a million trials would run for months
MOST_SEED = 2**63 - 1  # a seed is stored as a 64-bit integer (graph files, results)
count = whole(1, f"a whole number from 1 to {MOST_TRIALS}", MOST_TRIALS)
non_negative = whole(0, "a whole number from 0 to 2^63 - 1", MOST_SEED)


def seed_list(text: str) -> list[int]:
    """An argparse type: seeds separated by commas, each a whole number of at least 0,
    none twice."""
    if any(not part.strip() for part in text.split(",")):
        raise argparse.ArgumentTypeError(f"an empty seed in {text!r}; expected e.g. 1,2,3")
    seeds = [non_negative(part.strip()) for part in text.split(",")]
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"a seed is given twice in {text!r}")
    return seeds


WORKERS_HELP = "worker processes (default one per core; the same results for any count)"


def worker_processes(requested: int | None) -> int | None:
    """``--workers`` as given (None: the command's default), but at most one per core this
    process may run on, with a word that it was cut: each worker holds a workcell of its own
    (about 1.5 GB), more of them than cores run no faster, and the results are the same for
    any count, so that ``--workers 64`` on a small machine does not exhaust its memory."""
    if requested is None:
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cores = cores or 1
    if requested > cores:
        log.warning(
            "pps-drake: --workers %d: this machine gives %d cores; running %d worker processes "
            "(the results are the same)",
            requested,
            cores,
            cores,
        )
        return cores
    return requested

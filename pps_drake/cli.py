"""The ``pps-drake`` command: the parsers and work of ``pps_drake.commands``, logging set by
``-v`` and ``-q``, and errors that say what is wrong in one line."""

from __future__ import annotations

import argparse
import errno
import logging
import os
import signal
import sys
import threading
from pathlib import Path

from pps_drake.commands import (
    build_graph,
    experiment,
    graph_info,
    pool,
    replay,
    reproduce,
    sim,
)
from pps_drake.commands.args import HelpFormatter, Parser, UsageError, verbosity
from pps_drake.processes import DRAKE_LOG

COMMANDS = (sim, build_graph, experiment, pool, reproduce, replay, graph_info)
log = logging.getLogger("pps_drake")


def _version() -> str:
    """pps-drake's version, with the Drake and Python it runs on."""
    from importlib.metadata import PackageNotFoundError, version

    from pps_drake import __version__

    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "unknown"
    return f"pps-drake {__version__} (drake {drake}, Python {sys.version.split()[0]})"


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="pps-drake",
        description="The Peri-Personal Space Graph on a simulated Baxter (Drake).",
        formatter_class=HelpFormatter,
        parents=[verbosity()],
    )
    parser.add_argument("--version", action="version", version=_version())
    commands = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add(commands)
    return parser


class _Stderr(logging.Handler):
    """Writes each record to the ``sys.stderr`` of the moment (tests replace it)."""

    def emit(self, record: logging.LogRecord) -> None:
        print(self.format(record), file=sys.stderr, flush=True)


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """The package's messages on stderr: INFO by default, DEBUG with ``-v``, warnings and
    errors only with ``-q`` (which also turns off the progress bars, here and in the
    processes this one starts). Drake's messages: warnings and errors, INFO with ``-v``."""
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    for handler in list(log.handlers):
        log.removeHandler(handler)
    log.addHandler(_Stderr())
    log.setLevel(level)
    log.propagate = False
    import pydrake.common  # noqa: F401  (its first import sets the "drake" logger's level)

    # Drake's own INFO lines (its collision checker's context counts, Meshcat's URL) are its
    # internals: shown with -v only.
    drake = logging.INFO if verbose else logging.WARNING
    logging.getLogger("drake").setLevel(drake)
    os.environ[DRAKE_LOG] = logging.getLevelName(drake)  # for the workers it starts
    if quiet:
        os.environ["TQDM_DISABLE"] = "1"


# The errors whose message says it all (what is wrong, where, what to do): said in one
# line, exit code 2. Each is looked up only if its module was loaded, since only then can
# it have been raised; importing them all would cost every command a second.
KNOWN_ERRORS = {
    "pps_drake.workcell.scenario": "ScenarioError",
    "pps_drake.graph.build": "BuildError",
    "pps_drake.graph.store": "GraphFileError",
    "pps_drake.agent.knowledge": "AgentFileError",
    "pps_drake.experiments.results": "ExperimentError",
}


def _known_errors() -> tuple[type[Exception], ...]:
    loaded = [getattr(sys.modules[m], name) for m, name in KNOWN_ERRORS.items() if m in sys.modules]
    return (UsageError, *loaded)


_RESUME = {
    "experiment": "; finished work is kept (rerun the same command to resume)",
    "build-graph": "; finished work is kept (add --resume to finish it)",
    "reproduce": "; finished steps are kept (rerun the same command to resume)",
}
# Where each command keeps its finished work, under its --out: none there, nothing was kept.
_KEPT_IN = {"experiment": "trials.jsonl", "build-graph": ".partial", "reproduce": ""}


def _resume_hint(command: str, out: str | None) -> str:
    """What the interrupted ``command`` kept (``_RESUME``), or that it had finished nothing
    yet when its --out holds no checkpoint (a Ctrl-C in its first seconds)."""
    if command not in _RESUME:
        return ""
    kept = _KEPT_IN[command]  # a reproduce run keeps its running step's work in its folder
    where = Path(f"{out}{kept}") if kept.startswith(".") else Path(str(out)) / kept
    if out is not None and not where.exists():
        return "; it had finished nothing yet (run the same command again to start)"
    return _RESUME[command]


class _Interrupts:
    """Ctrl-C (SIGINT) while a command runs. The first raises KeyboardInterrupt, as Python's
    own handler does: the command stops cleanly, keeping its finished work, which can take
    a while (a worker pool lets each worker finish its item; at exit, Python joins them).
    A second ends every worker process at once (SIGKILL) and the command with exit code
    130: nothing the first had kept is lost (checkpoints are committed per item)."""

    def __init__(self, command: str, out: str | None = None) -> None:
        self.command = command
        self.out = out
        self.interrupted = False
        self.previous = None

    def __enter__(self) -> _Interrupts:
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, kind, error, traceback) -> None:
        # Once interrupted, the process is on its way out (Python still joins the workers
        # at exit): a second Ctrl-C must still end it. Otherwise, as it was.
        if self.previous is not None and not self.interrupted:
            signal.signal(signal.SIGINT, self.previous)

    def _handle(self, signum, frame) -> None:
        if not self.interrupted:
            self.interrupted = True
            raise KeyboardInterrupt
        if "multiprocessing" in sys.modules:
            children = sys.modules["multiprocessing"].active_children()
            for child in children:
                child.kill()
            for child in children:
                child.join(timeout=2)
        hint = _resume_hint(self.command, self.out)
        line = f"pps-drake: interrupted again: stopped at once{hint}\n"
        os.write(2, line.encode())
        os._exit(130)


def _output_failed(error: OSError) -> int | None:
    """Exit code 1 for output that could not be written: into a closed pipe, quietly; into
    a full disk, in one line; 2 for a file name too long, in one line. None for any other
    OSError (the caller raises it)."""
    if isinstance(error, BrokenPipeError):
        # The reader stopped reading (``| head``): nothing more to say, to anyone.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    if error.errno == errno.ENAMETOOLONG:  # a path no file system here can hold
        name = str(error.filename or "a path")
        print(
            f"pps-drake: error: {name[:80]}... ({len(name)} characters): {error.strerror}; "
            "use a shorter name (at most 255 bytes a folder or file)",
            file=sys.stderr,
            flush=True,
        )
        return 2
    if error.errno != errno.ENOSPC:
        return None
    try:
        sys.stdout.flush()  # a full disk under another file leaves stdout as it was
    except OSError:
        # What stdout still buffers cannot be written either: Python's flush at exit would
        # fail again (a second message, exit code 120), so stdout goes nowhere from here.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    # Said on stderr as logging would say it (logging is not set up before the arguments).
    what = error.filename or "the output"
    print(f"pps-drake: error: cannot write {what}: {error.strerror}", file=sys.stderr, flush=True)
    return 1


def main(argv: list[str] | None = None) -> int:
    from pps_drake.provenance import capture

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
    except OSError as e:  # --help or --version, written nowhere
        if (code := _output_failed(e)) is None:
            raise
        return code
    capture(argv)
    configure_logging(getattr(args, "verbose", False), getattr(args, "quiet", False))
    with _Interrupts(args.command, getattr(args, "out", None)) as interrupts:
        try:
            code = args.run(args)
            sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
            return code
        except OSError as e:
            if (code := _output_failed(e)) is None:
                raise
            return code
        except Exception as e:
            if type(e).__name__ == "BrokenProcessPool":  # concurrent.futures's, not imported
                log.error(
                    "pps-drake: error: a worker process was killed (by a signal, or the "
                    "system out of memory)%s",
                    _resume_hint(args.command, interrupts.out),
                )
                return 1
            if not isinstance(e, _known_errors()):
                raise
            log.error("pps-drake: error: %s", e)
            return 2
        except KeyboardInterrupt:
            interrupts.interrupted = True  # raised by another handler's Ctrl-C
            log.error("pps-drake: interrupted%s", _resume_hint(args.command, interrupts.out))
            return 130


if __name__ == "__main__":
    sys.exit(main())

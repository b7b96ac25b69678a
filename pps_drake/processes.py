"""Worker processes that end with the process that started them.

A pool's workers are shut down by their parent; a parent that is killed (SIGKILL, the
machine's out-of-memory killer) cannot, and its workers would wait for work forever,
holding their diagrams' memory. Every worker process of pps_drake watches its parent
instead (``pps_drake/__init__.py`` starts the watch where the package is imported in a
``multiprocessing`` child).

A Ctrl-C at the terminal reaches the command and its workers alike. The command stops
cleanly (``cli``); a worker still importing its modules or loading its workcell would print
a traceback of where it was, so until it is ready for work (``started``, its pool's
initializer) a worker ends at a Ctrl-C without a word, and from then on stops its item at
one as any process does.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time

PERIOD = 0.5  # s between looks at the parent
DRAKE_LOG = "PPS_DRAKE_DRAKE_LOG"  # the "drake" logger's level a command set, for its workers


def drake_log_level_of_parent() -> None:
    """In a worker, Drake's logger at the level its command set (``cli.configure_logging``
    leaves it in DRAKE_LOG), so that a worker says no more than its parent. Drake's first
    import sets the logger's level, so it is imported first."""
    level = os.environ.get(DRAKE_LOG)
    if level:
        import logging

        import pydrake.common  # noqa: F401

        logging.getLogger("drake").setLevel(level)


def end_with_parent(period: float = PERIOD) -> bool:
    """In a ``multiprocessing`` child, starts a daemon thread that ends the process as soon
    as its parent is gone (it is then re-parented, so its parent id changes). Returns
    whether it started one (False in a process that no multiprocessing parent started).

    A spawned child imports the package while it unpickles its work, before
    ``multiprocessing.parent_process()`` is set but after it has taken its own name."""
    child = multiprocessing.current_process().name != "MainProcess"
    if not child and multiprocessing.parent_process() is None:
        return False
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(1)

    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()
    return True


def quiet_interrupts() -> None:
    """Ctrl-C (SIGINT) ends this process at once, saying nothing (exit code 130): a
    worker's, until it is ``started``, when it has nothing of its own to lose yet."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda signum, frame: os._exit(130))


def started(init, *args) -> None:
    """A worker pool's initializer: ``init(*args)``, then Ctrl-C raises KeyboardInterrupt
    again (Python's own handler), stopping the item at work. ``init`` must be a module-level
    function (the worker imports it)."""
    init(*args)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)

"""Worker processes that end with the process that started them.

A pool's workers are shut down by their parent; a parent that is killed (SIGKILL, the
machine's out-of-memory killer) cannot, and its workers would wait for work forever,
holding their diagrams' memory. Every worker process of pps_drake watches its parent
instead (``pps_drake/__init__.py`` starts the watch where the package is imported in a
``multiprocessing`` child).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time

PERIOD = 0.5  # s between looks at the parent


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

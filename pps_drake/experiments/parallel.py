"""Independent trials in worker processes, logged in their own order.

An experiment whose trials do not depend on one another (the reach paper's Experiments 5
and 6, every grasp-paper experiment) lists them as jobs; ``run_jobs`` runs those its log
does not hold yet, in ``workers`` processes (or in this one), and appends each record in job
order whatever order they finish in, so the log is the same for any number of workers.
Each worker builds its own diagrams from the graph file; ``init`` sets a worker up once
(loading the graph), ``run_one`` runs one job there.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

from tqdm import tqdm

from pps_drake.experiments.results import TrialLog

MAX_TRIALS_PER_WORKER = 20  # trials a worker process runs before a fresh one takes over


def run_jobs(
    jobs: list[tuple[tuple, dict]],
    log: TrialLog,
    workers: int,
    init: Callable[..., None],
    init_args: tuple,
    run_one: Callable[..., dict],
    desc: str,
    progress: bool = True,
) -> None:
    """Runs ``jobs`` — (arguments of ``run_one``, fields added to its record) — after the
    ones already in ``log``, appending ``{"trial": k, **fields, **record}`` in job order.
    ``init`` and ``run_one`` must be module-level functions (workers import them)."""
    start = len(log.records)
    todo = list(enumerate(jobs))[start:]
    if not todo:
        return
    with tqdm(total=len(jobs), initial=start, desc=desc, disable=not progress) as bar:
        finished: dict[int, dict] = {}

        def take(index: int, record: dict) -> None:
            finished[index] = record
            while len(log.records) in finished:
                k = len(log.records)
                log.append({"trial": k, **jobs[k][1], **finished.pop(k)})
                bar.update()

        if workers <= 1:
            init(*init_args)
            for index, (args, _) in todo:
                take(index, run_one(*args))
            return
        # A fresh pool for every few trials per worker: a trial's diagram leaves memory
        # behind that a process does not give back (pydrake keeps every diagram holding a
        # Python system; tests/test_processes.py), and max_tasks_per_child hangs the pool in
        # Python 3.11.
        context = multiprocessing.get_context("spawn")
        size = MAX_TRIALS_PER_WORKER * workers
        for first in range(0, len(todo), size):
            with ProcessPoolExecutor(
                workers, context, initializer=init, initargs=init_args
            ) as pool:
                chunk = todo[first : first + size]
                futures = [(index, pool.submit(run_one, *args)) for index, (args, _) in chunk]
                try:
                    for index, future in futures:
                        take(index, future.result())
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise

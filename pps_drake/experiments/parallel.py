"""Independent trials in worker processes, logged in their own order.

An experiment whose trials do not depend on one another (the reach paper's Experiments 5
and 6, every grasp-paper experiment) lists them as jobs; ``run_jobs`` runs those its log
does not hold yet, in ``workers`` processes (or in this one), and appends each record in job
order whatever order they finish in, so the log is the same for any number of workers.
Each worker loads the graph file once (``init``) and runs job after job (``run_one``) in one
workcell of its own, reused from trial to trial (``experiments.world.trial_world``).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

from pps_drake.experiments.results import TrialLog
from pps_drake.processes import started
from pps_drake.progress import bar as progress_bar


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
    with progress_bar(len(jobs), start, desc, progress) as bar:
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
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            workers, context, initializer=started, initargs=(init, *init_args)
        ) as pool:
            futures = [(index, pool.submit(run_one, *args)) for index, (args, _) in todo]
            try:
                for index, future in futures:
                    take(index, future.result())
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise

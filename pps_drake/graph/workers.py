"""Rendering work of a graph build, spread over worker processes.

Each item (a node's percepts, an edge's swept region) is a pure function of its inputs and
its time stamp, so results do not depend on how many workers there are or in which order
they finish. Diagrams do not pickle: each worker builds its own workcell from the
scenario's YAML text.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import numpy as np

from pps_drake.graph.percepts import PerceptRenderer, VideoRecorder, kinematic_swept
from pps_drake.processes import started
from pps_drake.workcell.scenario import LoadScenarioText

_STATE: dict[str, object] = {}


def init(scenario_yaml: str, video: bool) -> None:
    scenario = LoadScenarioText(scenario_yaml)
    _STATE["renderer"] = PerceptRenderer(scenario)
    if video:
        _STATE["recorder"] = VideoRecorder(scenario)


def node_task(i: int, q: np.ndarray, time: float) -> tuple[int, dict[str, np.ndarray]]:
    """P(n_i, c) for every camera, flattened to ``{camera}/{array}`` entries."""
    arrays = {}
    for camera, view in _STATE["renderer"].observe(q, time).items():
        arrays[f"{camera}/rgb"] = view.rgb
        arrays[f"{camera}/gripper"] = view.gripper
        if view.depth is not None:
            arrays[f"{camera}/depth"] = view.depth
            centre = view.hand_centre if view.hand_centre is not None else (np.nan,) * 3
            arrays[f"{camera}/hand_centre"] = np.array(centre)
    return i, arrays


def gripper_task(i: int, q: np.ndarray, time: float) -> tuple[int, dict[str, np.ndarray]]:
    """G(I) in every camera at q."""
    return i, _STATE["renderer"].gripper_masks(q, time)


def surface_task(i: int, q: np.ndarray, time: float) -> tuple[int, dict[str, np.ndarray]]:
    """G(I) in every camera at q, and each depth camera's depth image as ``{camera}/depth``."""
    return i, _STATE["renderer"].gripper_and_depth(q, time)


def pair_task(
    e, q_i, q_j, g_i, g_j, time, frame_step, arm=None
) -> tuple[int, dict[str, np.ndarray]]:
    """Kinematic frames along q_i -> q_j, ``frame_step`` rad apart (sampled graphs)."""
    return e, kinematic_swept(_STATE["renderer"], q_i, q_j, g_i, g_j, time, frame_step, arm)


def video_task(e, q_i, q_j, time, background=None) -> tuple[int, dict[str, np.ndarray]]:
    """A simulated video of the move q_i -> q_j (Learning Graph)."""
    return e, _STATE["recorder"].swept(q_i, q_j, time, background)


def run(
    function: Callable,
    tasks: Iterable[tuple],
    on_result: Callable[[int, dict], None],
    scenario_yaml: str,
    workers: int,
    video: bool = False,
) -> None:
    """Calls ``function(*task)`` for every task and ``on_result(index, arrays)`` in the
    calling process as each finishes (so checkpoints are written by one process)."""
    tasks = list(tasks)
    if not tasks:
        return
    if workers <= 1:
        init(scenario_yaml, video)
        for task in tasks:
            on_result(*function(*task))
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        workers, context, initializer=started, initargs=(init, scenario_yaml, video)
    ) as pool:
        queue = iter(tasks)
        pending = set()
        try:
            while True:
                # Keep a few tasks queued per worker; hand each result over as it arrives.
                for task in queue:
                    pending.add(pool.submit(function, *task))
                    if len(pending) >= 2 * workers:
                        break
                if not pending:
                    break
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    on_result(*future.result())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise

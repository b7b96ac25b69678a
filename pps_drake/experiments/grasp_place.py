"""Experiment 3 (ours, beyond the grasp paper): carry and place what the agent grasps
(``grasp-place``; the grasp paper's §III "ungrasp" and §VII "larger tasks").

Each trial places the block and a flat mark apart on the table (``place_trial``); the agent
grasps the block with ``closed-loop`` at its adopted opening, carries it along the PPS Graph
to the mark as it sees it, lowers it, lets go and looks (``agent.place``). The results count
over every trial: a trial whose grasp fails has placed nothing. The paper has no such
experiment and no number to compare with.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments import grasp_figures
from pps_drake.experiments.grasp import _WORKER, PLACEMENTS, _finish, _init_worker
from pps_drake.experiments.grasp_trial import grasp_setting
from pps_drake.experiments.parallel import run_jobs
from pps_drake.experiments.place_trial import (
    MARK,
    PLACE_TOLERANCE,
    in_view,
    place_placements,
    run_place_trial,
)
from pps_drake.experiments.results import ExperimentError, Identity, TrialLog, judged
from pps_drake.workcell.scenario import ObjectPlacement, Scenario, with_objects

METHOD = "closed-loop"  # the grasp that begins the carry
MARK_DRAWS = 3  # the mark's generator: (seed, trial, MARK_DRAWS)
TABLE_HALF = (0.35, 0.55)  # m: half the table top's sides (pps_drake/data/table)


def _run_one(task: Task, block: list[float], mark: list[float]) -> dict:
    return run_place_trial(
        _WORKER["setting"],
        _WORKER["knowledge"],
        task,
        ObjectPlacement(*block),
        ObjectPlacement(x=mark[0], y=mark[1]),
    )


def _placements(seed: int, t: int, setting, mark) -> tuple[list[float], list[float]]:
    """Trial t's block as Experiment 2's trial t (its generator), the mark from its own."""
    rngs = np.random.default_rng([seed, t]), np.random.default_rng([seed, t, MARK_DRAWS])
    block, mark = place_placements(setting, *rngs, mark)
    return [block.x, block.y, block.yaw], [mark.x, mark.y]


def fixed_mark(scenario: Scenario, source: str) -> tuple[Scenario, ObjectPlacement | None]:
    """The scenario's objects less the mark, and the mark's place where the scenario gives
    one (``objects.blue_mark``: every trial's), else None (drawn per trial)."""
    if MARK not in scenario.objects:
        return scenario, None
    objects = {k: v for k, v in scenario.objects.items() if k != MARK}
    if not objects:
        raise ExperimentError(
            f"{source}: key 'objects' holds only {MARK}; grasp-place needs the block to carry "
            "as well, the first object"
        )
    return with_objects(scenario, objects), scenario.objects[MARK]


def _check_mark(setting, mark: ObjectPlacement | None, source: str) -> None:
    """A mark the scenario places lies whole on the table top and in the camera's view;
    refused by key otherwise."""
    if mark is None:
        return
    x_table, y_table = setting.scenario.table_position
    if abs(mark.x - x_table) > TABLE_HALF[0] - 0.04 or abs(mark.y - y_table) > TABLE_HALF[1] - 0.04:
        raise ExperimentError(
            f"{source}: key 'objects.{MARK}' at x={mark.x}, y={mark.y} does not lie whole on "
            f"the table top (centred at x={x_table}, y={y_table}, {2 * TABLE_HALF[0]} x "
            f"{2 * TABLE_HALF[1]} m); place it on the table, in the camera's view"
        )
    if not in_view(setting, mark):
        raise ExperimentError(
            f"{source}: key 'objects.{MARK}' at x={mark.x}, y={mark.y} lies outside the "
            "depth camera's view, where the agent cannot see it; place it on the table in "
            "view (or leave it out: each trial then draws one)"
        )


def place_outcomes(records: list[dict]) -> tuple[dict, dict]:
    """The metrics (``grasp``, ``dropped``, ``place``: each judged both ways over every
    trial, with agreement) and the measures (``place_error_cm`` over the trials that
    lowered the block: median and quartiles)."""
    truth = [r["truth"] for r in records]
    place = [r.get("place") or {} for r in records]
    perceived_grasp = [bool(r.get("perceived_grasp")) for r in records]
    metrics = {
        "grasp": judged([t["grasp"] for t in truth], perceived_grasp),
        "dropped": judged(
            [t["dropped"] for t in truth],
            [g and p.get("held") is False for g, p in zip(perceived_grasp, place, strict=True)],
        ),
        "place": judged(
            [t["place"] for t in truth], [bool(p.get("perceived_place")) for p in place]
        ),
    }
    errors = [t["place_error_cm"] for t in truth if t["carried"]]
    q25, q50, q75 = np.percentile(errors, [25, 50, 75]) if errors else (None,) * 3
    measures = {
        "carried": {"count": len(errors), "n": len(records)},
        "place_error_cm": {
            "n": len(errors),
            "median": None if q50 is None else float(q50),
            "quartiles": None if q25 is None else [float(q25), float(q75)],
            "tolerance": 100 * PLACE_TOLERANCE,
        },
    }
    return metrics, measures


def run_place(
    graph,
    graph_path,
    knowledge: Knowledge,
    trials,
    seed,
    out: Path,
    scenario: Scenario,
    scenario_name: str,
    workers,
    identity: Identity | None = None,
):
    """Experiment 3: ``trials`` (PLACEMENTS) carries and places at the adopted opening."""
    digest = graph.digest()
    scenario, mark = fixed_mark(scenario, scenario_name)
    setting = grasp_setting(graph, scenario)
    _check_mark(setting, mark, scenario_name)
    n = trials or PLACEMENTS
    opening = knowledge.grasp["opening"]
    header = {"experiment": "grasp-place", "graph": digest, "seed": seed, "trials": n}
    header |= {"methods": [METHOD], "opening": opening}
    log = TrialLog(out / "trials.jsonl", header, identity)
    start, done_before = time.perf_counter(), len(log.records)
    task = Task("place", method=METHOD, opening=opening, seed=seed)
    jobs = []
    for t in range(n):
        block, placed = _placements(seed, t, setting, mark)
        jobs.append(((task, block, placed), {"placement_index": t}))
    run_jobs(
        jobs,
        log,
        workers,
        _init_worker,
        (str(graph_path), knowledge.to_dict(), scenario),
        _run_one,
        "grasp-place",
    )
    records = log.records
    metrics, measures = place_outcomes(records)
    figures = [grasp_figures.place_errors(records, out / "fig_place.png")]
    return _finish(
        knowledge,
        out,
        "grasp-place",
        graph,
        digest,
        seed,
        records,
        done_before,
        start,
        figures,
        paper_experiment=None,
        scenario=scenario_name,
        placements=n,
        opening=opening,
        methods=[METHOD],
        metrics=metrics,
        measures=measures,
        home_node=setting.home,
        placement_region=setting.region(),
    )

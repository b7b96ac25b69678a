"""The grasp paper's experiments (§VI, Figs. 3–5), on the ``grasp`` scenario: the practice,
Experiment 2, and what every grasp experiment shares (its trials in worker processes, its
placements, its results). Experiment 1 and the wrist's practice, which repeat the
practice's grasps, are ``experiments.grasp_repeats``; what the trials add up to,
``experiments.grasp_outcomes``.

- ``grasp-reach``: reach practice with the Palmar reflex on and the gripper fully open
  (PRACTICE_OPENING), the baseline reach of §IV, until the agent has perceived
  SOURCE_GRASPS accidental grasps (or ``--trials`` trials). The agent learns its camera's
  persistent-change threshold a_c from the practice (reach paper Fig. 5's rule).
- ``grasp`` (Experiment 2, Figs. 4–5): 40 random placements, the same for every method,
  at the adopted opening.

Trials are independent of one another (the agent learns only between experiments), so
they run in ``workers`` processes, each loading the graph itself; the log and results are
the same for any number of workers.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from pps_drake.agent.grasp_planner import GraspPlanner
from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.methods import BY_NAME, GRASP_METHODS
from pps_drake.agent.state import Task
from pps_drake.experiments import grasp_figures
from pps_drake.experiments.grasp_outcomes import (
    PLANNED_FINAL,
    attempts_summary,
    first_attempt,
    landing_summary,
    motion_summary,
    practice_shift,
    practice_threshold,
    rates,
)
from pps_drake.experiments.grasp_trial import grasp_placement, grasp_setting, run_grasp_trial
from pps_drake.experiments.parallel import run_jobs
from pps_drake.experiments.results import (
    ExperimentError,
    Identity,
    TrialLog,
    metric,
    rate_per_minute,
    write_results,
)
from pps_drake.graph.store import load_graph
from pps_drake.learning.approach import learn_approach
from pps_drake.planning.grasp import APPROACH_FEATURES
from pps_drake.workcell.scenario import ObjectPlacement, Scenario

PRACTICE_OPENING = 1.0
SOURCE_GRASPS = 6
PRACTICE_LIMIT = 300  # trials of practice at most
PRACTICE_BATCH = 10  # practice runs in batches; it stops after the batch with the 6th grasp
PLACEMENTS = 40
PAPER = {  # Experiment 2's methods: agent.methods (ours, beyond the paper: no number of its own)
    # The practice is the reach paper's reaching (its 90% reach, §III); the paper gives no
    # rate for its accidental grasps or Palmar bumps (Fig. 4's baseline row is Experiment 2).
    "grasp-reach": {"reach": 0.90, "grasp": None, "palmar_bump": None},
    **{m.name: m.paper_rates() for m in GRASP_METHODS},
    "grasp-wrist": {"reach": None, "grasp": None, "palmar_bump": None},
}

_WORKER: dict = {}


# ----------------------------------------------------------------- running trials
def _init_worker(graph_path: str, knowledge: dict, scenario: Scenario) -> None:
    graph = load_graph(graph_path, verify=False)
    _WORKER["setting"] = grasp_setting(graph, scenario)  # as the parent loaded it
    _WORKER["knowledge"] = Knowledge.from_dict(knowledge)


def _run_one(task: Task, placement: list[float]) -> dict:
    x, y, yaw = placement
    return run_grasp_trial(
        _WORKER["setting"], _WORKER["knowledge"], task, ObjectPlacement(x=x, y=y, yaw=yaw)
    )


def _run_trials(
    graph_path: Path,
    knowledge: Knowledge,
    jobs: list[tuple[Task, list[float], dict]],
    log: TrialLog,
    workers: int,
    desc: str,
    scenario: Scenario,
) -> None:
    """Runs ``jobs`` (task, placement, fields for the log) after the ones already in the log
    (``experiments.parallel.run_jobs``), in the objects of ``scenario``."""
    run_jobs(
        [((task, placement), fields) for task, placement, fields in jobs],
        log,
        workers,
        _init_worker,
        (str(graph_path), knowledge.to_dict(), scenario),
        _run_one,
        desc,
    )


def _placement(seed: int, t: int, setting) -> list[float]:
    p = grasp_placement(setting, np.random.default_rng([seed, t]))
    return [p.x, p.y, p.yaw]


def _finish(
    knowledge: Knowledge,
    out: Path,
    experiment: str,
    graph,
    digest: str,
    seed: int,
    records: list[dict],
    done_before: int,
    start: float,
    figures: list[Path],
    **fields,
) -> tuple[Knowledge, dict]:
    """Records the experiment in the agent's history and writes results.json (``digest``:
    the graph's, computed once by the caller)."""
    minutes = (time.perf_counter() - start) / 60
    results = write_results(
        out,
        experiment=experiment,
        graph=digest,
        graph_kind=graph.info.kind,
        seed=seed,
        trials=len(records),
        **fields,
        trials_per_minute=rate_per_minute(len(records) - done_before, minutes),
        figures=[p.name for p in figures],
    )
    return knowledge, {"results": str(results)}


def _thresholds(knowledge: Knowledge, graph) -> tuple[float | None, float | None]:
    """a_c and the centre's shift threshold of the grasp camera, where the practice learned
    them."""
    camera = sorted(graph.cameras)[0]
    return (
        (knowledge.grasp.get("thresholds") or {}).get(camera),
        (knowledge.grasp.get("shift_thresholds") or {}).get(camera),
    )


# ----------------------------------------------------------------- experiments
def run_practice(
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
    """grasp-reach: practice until SOURCE_GRASPS perceived grasps (``trials`` caps it)."""
    digest = graph.digest()
    setting = grasp_setting(graph, scenario)
    limit = trials or PRACTICE_LIMIT
    header = {"experiment": "grasp-reach", "graph": digest, "seed": seed, "limit": limit}
    log = TrialLog(out / "trials.jsonl", header, identity)
    start, done_before = time.perf_counter(), len(log.records)
    task = Task("grasp", method="baseline", opening=PRACTICE_OPENING, seed=seed)

    def grasps() -> int:
        return sum(bool(r.get("perceived_grasp")) for r in log.records)

    while len(log.records) < limit and (trials or grasps() < SOURCE_GRASPS):
        n = min(limit, len(log.records) + PRACTICE_BATCH) if not trials else limit
        jobs = [(task, _placement(seed, t, setting), {}) for t in range(n)]
        _run_trials(graph_path, knowledge, jobs, log, workers, "grasp-reach practice", scenario)
        _check_plans(log.records, graph, graph_path, setting.home)
    records = log.records
    a, fit = practice_threshold(records)
    shift, shift_fit = practice_shift(records)
    camera = sorted(graph.cameras)[0]
    if a is not None:
        knowledge.grasp["thresholds"] = {camera: a}
    if shift is not None:
        knowledge.grasp["shift_thresholds"] = {camera: shift}
    knowledge.grasp["practice"] = {
        "seed": seed,
        "graph": digest,
        # Absolute: grasp-openness reads the log from any working folder.
        "out": os.path.abspath(out),
        "sources": [r["trial"] for r in records if r.get("perceived_grasp")],
    }
    approach = _learn_approach(graph, records, seed)
    if "model" in approach:
        knowledge.grasp["approach"] = approach | {"seed": seed, "graph": digest}
    metrics = rates(records, (a, shift), PAPER["grasp-reach"])
    figures = [
        grasp_figures.rate_panel(
            {"practice": metrics}, "grasp-reach practice", out / "fig_practice.png"
        ),
        grasp_figures.placements(
            graph, setting, {"practice": records}, out / "fig_practice_placements.png"
        ),
    ]
    return _finish(
        knowledge,
        out,
        "grasp-reach",
        graph,
        digest,
        seed,
        records,
        done_before,
        start,
        figures,
        paper_experiment=None,
        scenario=scenario_name,
        opening=PRACTICE_OPENING,
        trials_until_six_grasps=_trials_until(records, SOURCE_GRASPS),
        metrics=metrics,
        threshold={"camera": camera, "a": a, "fit": fit, "shift": shift, "shift_fit": shift_fit},
        approach={k: v for k, v in approach.items() if k != "model"},
        home_node=setting.home,
        placement_region=setting.region(),
    )


def _check_plans(records: list[dict], graph, graph_path, home: int) -> None:
    """Stops a practice whose first batch planned nothing from its home node (the agent's
    own account: no record has a plan), rather than running to its limit."""
    if len(records) < PRACTICE_BATCH or any(r.get("plan") for r in records):
        return
    components = graph.components()
    raise ExperimentError(
        f"grasp-reach: the agent planned no grasp in its first {len(records)} trials from "
        f"home node {home} of {graph_path} ({len(graph.out_edges(home))} edges out; the graph "
        f"has {len(components)} components, the largest {len(components[0])} of "
        f"{graph.num_nodes} nodes): build the graph with more --nodes or another --seed"
    )


def _learn_approach(graph, records: list[dict], seed: int) -> dict:
    """The approach model (``learning.approach``) from the practice's final edges and its
    perceived grasps, as a dict; without one, why."""
    planner = GraspPlanner.of(graph, sorted(graph.cameras)[0])
    rows = [(planner.trial_approach(r), bool(r.get("perceived_grasp"))) for r in records]
    rows = [(x, y) for x, y in rows if x is not None]
    try:
        model = learn_approach(np.array([x for x, _ in rows]), np.array([y for _, y in rows]), seed)
    except ValueError as e:
        return {"why": str(e), "features": list(APPROACH_FEATURES)}
    return model.to_dict() | {"features": list(APPROACH_FEATURES)}


def _trials_until(records: list[dict], count: int) -> int | None:
    seen = 0
    for k, r in enumerate(records):
        seen += bool(r.get("perceived_grasp"))
        if seen == count:
            return k + 1
    return None


def run_methods(
    graph,
    graph_path,
    knowledge: Knowledge,
    trials,
    seed,
    out: Path,
    scenario: Scenario,
    scenario_name: str,
    workers,
    methods,
    identity: Identity | None = None,
):
    """Experiment 2: the same placements for every method at the adopted opening."""
    digest = graph.digest()
    setting = grasp_setting(graph, scenario)
    n = trials or PLACEMENTS
    opening = knowledge.grasp["opening"]
    header = {
        "experiment": "grasp",
        "graph": digest,
        "seed": seed,
        "trials": n,
        "methods": list(methods),
        "opening": opening,
    }
    log = TrialLog(out / "trials.jsonl", header, identity)
    start, done_before = time.perf_counter(), len(log.records)
    placements = [_placement(seed, t, setting) for t in range(n)]
    learned = (knowledge.grasp.get("wrist") or {}).get("offset")
    jobs = [
        (
            Task("grasp", method=m, opening=opening, seed=seed, wrist_offset=learned),
            placements[t],
            {"placement_index": t},
        )
        for m in methods
        for t in range(n)
    ]
    _run_trials(graph_path, knowledge, jobs, log, workers, "grasp methods", scenario)
    records = log.records
    thresholds = _thresholds(knowledge, graph)
    by_method = {m: [r for r in records if r["method"] == m] for m in methods}
    metrics, rows, measures = {}, {}, {}
    for m, rs in by_method.items():
        rows[m] = rates(rs, thresholds, PAPER[m])
        for key, value in rows[m].items():
            metrics[f"{m}.{key}"] = value
        metrics[f"{m}.grasp_first"] = first_attempt(rs, thresholds)
        measures[f"{m}.attempts"] = attempts_summary(rs)
        for key, value in motion_summary(rs).items():
            measures[f"{m}.{key}"] = value
        if BY_NAME[m].final_move == "jacobian":  # only eq. 4's off-graph move is checked
            struck = sum(r["truth"]["struck_table"] for r in rs)
            metrics[f"{m}.struck_table"] = metric(struck, len(rs))
        if m in PLANNED_FINAL:
            measures[f"{m}.landing_error_cm"] = landing_summary(rs)
    # Whether the agent found a candidate n_f for a placement (§IV) does not depend on the
    # method: the first method's trials say it for every placement.
    first = by_method[methods[0]]
    with_candidate = sum(r.get("plan") is not None for r in first)
    measures["placements_with_candidate"] = {
        "count": with_candidate,
        "n": len(first),
        "rate": with_candidate / len(first) if first else None,
    }
    figures = [
        grasp_figures.rate_panel(
            rows, "Experiment 2: grasp methods (Fig. 4)", out / "fig4_methods.png"
        ),
        grasp_figures.placements(graph, setting, by_method, out / "fig5_placements.png"),
        grasp_figures.cosines(records, out / "fig_cosines.png"),
        grasp_figures.landing_by_final_move(
            [r for r in records if r["method"] in PLANNED_FINAL], graph.q, out / "fig_landing.png"
        ),
        grasp_figures.grasps_by_approach(records, out / "fig_approach.png"),
    ]
    return _finish(
        knowledge,
        out,
        "grasp",
        graph,
        digest,
        seed,
        records,
        done_before,
        start,
        figures,
        paper_experiment=2,
        scenario=scenario_name,
        placements=n,
        opening=opening,
        methods=list(methods),
        metrics=metrics,
        measures=measures,
        home_node=setting.home,
        placement_region=setting.region(),
    )

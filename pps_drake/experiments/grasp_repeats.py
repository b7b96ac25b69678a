"""Experiment 1 (Fig. 3) and the wrist's practice (ours): the practice's grasps repeated with
one setting changed at a time, the opening (``grasp-openness``) or the opening's angle to the
target's axis (``grasp-wrist``), and the setting the agent adopts from them. Each repeat
puts the block back a few millimetres and degrees off its source's place (``replaced``): in
a deterministic simulation the block exactly in place would repeat its source."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pps_drake.agent.knowledge import AgentFileError, Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments import grasp_figures
from pps_drake.experiments.grasp import (
    PAPER,
    _finish,
    _placement,
    _run_trials,
    _thresholds,
)
from pps_drake.experiments.grasp_outcomes import (
    perceived,
    rates,
)
from pps_drake.experiments.grasp_trial import grasp_setting
from pps_drake.experiments.results import (
    Identity,
    TrialLog,
    judged_by_cluster,
    read_trials,
)
from pps_drake.planning.wrist import preferred_offset
from pps_drake.workcell.scenario import Scenario

OPENINGS = tuple(range(0, 101, 5))  # % (Fig. 3)
# Experiment 1's repeats of each source grasp: the block put back as a person would, a few
# millimetres and degrees off its source's placement (the same re-placements at every
# opening), so that a repeat is a new trial and not its source again.
REPEATS = 3
REPLACE_XY = 0.004  # m, at most from the source's place
REPLACE_YAW = np.radians(3.0)  # rad, at most from the source's yaw
WRIST_PRACTICE = 10  # placements of the wrist practice, each at every offset
WRIST_OFFSETS = tuple(range(0, 180, 15))  # degrees from the target's axis
WRIST_PLACEMENTS = 1000  # its placements' indices start here, apart from Experiment 2's
# Fig. 3: no grasp repeats below 70 % open, 17 % at 70 %, every one at 100 %.
PAPER_OPENNESS = {70: 0.17, 100: 1.0} | {o: 0.0 for o in OPENINGS if o < 70}


def run_openness(
    graph,
    graph_path,
    knowledge: Knowledge,
    seed,
    out: Path,
    scenario: Scenario,
    scenario_name: str,
    workers,
    identity: Identity | None = None,
):
    """Experiment 1: the practice's grasping trajectories at every opening (Fig. 3), each
    source grasp's block re-placed REPEATS times."""
    digest = graph.digest()
    practice = knowledge.grasp["practice"]
    source_log = Path(practice["out"]) / "trials.jsonl"
    if not source_log.is_file():
        raise AgentFileError(
            f"{source_log}: the practice log the agent file names (key 'grasp.practice.out') "
            "is missing; if its folder was moved, set that key to where it is now, else run "
            "`pps-drake experiment grasp-reach` again into that --out"
        )
    logged = read_trials(source_log)
    for k in practice["sources"]:  # the practice's perceived grasps, by trial number
        record = logged[k] if k < len(logged) else {}
        if record.get("trial") != k or not record.get("perceived_grasp") or "plan" not in record:
            raise AgentFileError(
                f"{source_log}: trial {k}, which the agent file names a perceived grasp "
                f"(key 'grasp.practice.sources'), is not one in this log of {len(logged)} "
                "trials: the log is not the practice the agent learned from (replaced, or cut "
                "short); give the practice's own log, or practise again (`pps-drake "
                "experiment grasp-reach`)"
            )
    sources = [logged[k] for k in practice["sources"]]
    if not sources:
        raise AgentFileError(
            f"the practice in {practice['out']} perceived no grasp to repeat; practise longer "
            "(`pps-drake experiment grasp-reach` with more --trials, or none for until 6)"
        )
    header = {
        "experiment": "grasp-openness",
        "graph": digest,
        "seed": seed,
        "sources": practice["sources"],
        "repeats": REPEATS,
        "replace": {"xy_m": REPLACE_XY, "yaw_rad": REPLACE_YAW},
    }
    log = TrialLog(out / "trials.jsonl", header, identity)
    start, done_before = time.perf_counter(), len(log.records)
    jobs = []
    for source in sources:
        replay = {k: source["plan"][k] for k in ("path", "n_f", "q_final")}
        for k in range(REPEATS):
            placement = replaced(source["placement"], seed, source["trial"], k)
            for opening in OPENINGS:
                task = Task(
                    "grasp", method="baseline", opening=opening / 100, seed=seed, replay=replay
                )
                fields = {"source": source["trial"], "repeat": k, "opening_percent": opening}
                jobs.append((task, placement, fields))
    _run_trials(graph_path, knowledge, jobs, log, workers, "grasp-openness", scenario)
    records = log.records
    thresholds = _thresholds(knowledge, graph)
    metrics, curve = {}, {}
    for opening in OPENINGS:
        rows = [r for r in records if r["opening_percent"] == opening]
        gt = [r["truth"]["grasp"] for r in rows]
        seen = [perceived(r, *thresholds)["grasp"] for r in rows]
        sources_of = [r["source"] for r in rows]  # a source's repeats share its trajectory
        metrics[f"grasp@{opening}"] = judged_by_cluster(
            gt, seen, sources_of, "source trajectory", PAPER_OPENNESS.get(opening)
        )
        curve[opening] = (sum(seen) / len(rows)) if rows else 0.0
    # The agent adopts the opening that repeated most grasps as it perceived them (ties: wider).
    adopted = max(OPENINGS, key=lambda o: (curve[o], o))
    knowledge.grasp["opening"] = adopted / 100
    figure = grasp_figures.figure_3(metrics, OPENINGS, out / "fig3_openness.png")
    return _finish(
        knowledge,
        out,
        "grasp-openness",
        graph,
        digest,
        seed,
        records,
        done_before,
        start,
        [figure],
        paper_experiment=1,
        scenario=scenario_name,
        source_grasps=len(sources),
        adopted_opening=adopted,
        metrics=metrics,
        measures={"repeats_per_opening": REPEATS, "trials_per_opening": len(sources) * REPEATS},
    )


def replaced(placement: list[float], seed: int, source: int, k: int) -> list[float]:
    """Repeat ``k``'s placement of a source grasp's block: its source's (x, y, yaw) moved
    uniformly within REPLACE_XY and turned within REPLACE_YAW, drawn from the seed."""
    rng = np.random.default_rng([seed, source, k, 1])
    radius, angle = REPLACE_XY * np.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
    x, y, yaw = placement
    return [
        float(x + radius * np.cos(angle)),
        float(y + radius * np.sin(angle)),
        float(yaw + rng.uniform(-REPLACE_YAW, REPLACE_YAW)),
    ]


def run_wrist_practice(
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
    """grasp-wrist (ours): the ``wrist`` method's reach to each of ``trials`` placements at
    the adopted opening, repeated at every offset of WRIST_OFFSETS; the agent adopts the
    offset at which it perceived grasps most often (``planning.wrist.preferred_offset``)."""
    digest = graph.digest()
    setting = grasp_setting(graph, scenario)
    n = trials or WRIST_PRACTICE
    opening = knowledge.grasp["opening"]
    header = {
        "experiment": "grasp-wrist",
        "graph": digest,
        "seed": seed,
        "placements": n,
        "offsets": list(WRIST_OFFSETS),
    }
    log = TrialLog(out / "trials.jsonl", header, identity)
    start, done_before = time.perf_counter(), len(log.records)
    jobs = [
        (
            Task("grasp", method="wrist", opening=opening, seed=seed, wrist_offset=np.radians(o)),
            _placement(seed, WRIST_PLACEMENTS + t, setting),
            {"placement_index": t, "offset_deg": o},
        )
        for t in range(n)
        for o in WRIST_OFFSETS
    ]
    _run_trials(graph_path, knowledge, jobs, log, workers, "grasp-wrist practice", scenario)
    records = log.records
    offsets = [(r.get("wrist") or {}).get("offset") for r in records]
    offsets = [np.nan if o is None else o for o in offsets]
    grasped = [bool(r.get("perceived_grasp")) for r in records]
    try:
        placements = [r["placement_index"] for r in records]
        offset, rate, count = preferred_offset(offsets, grasped, placements)
        learned = {"offset": offset, "smoothed_grasp_rate": rate, "grasps": count}
        knowledge.grasp["wrist"] = learned | {"seed": seed, "graph": digest, "out": str(out)}
    except ValueError as e:
        learned = {"offset": None, "why": str(e)}
    thresholds = _thresholds(knowledge, graph)
    # The offsets tried at one placement share its block and its path to n_p.
    by_placement = ([r["placement_index"] for r in records], "placement")
    metrics = rates(records, thresholds, PAPER["grasp-wrist"], by_placement)
    figures = [
        grasp_figures.wrist_offsets(records, learned["offset"], out / "fig_wrist.png"),
        grasp_figures.placements(
            graph, setting, {"wrist practice": records}, out / "fig_wrist_placements.png"
        ),
    ]
    truth = [r["truth"].get("opening_to_short_side_deg") for r in records]
    return _finish(
        knowledge,
        out,
        "grasp-wrist",
        graph,
        digest,
        seed,
        records,
        done_before,
        start,
        figures,
        paper_experiment=None,
        scenario=scenario_name,
        opening=opening,
        metrics=metrics,
        wrist={
            **learned,
            "offset_deg": None if learned["offset"] is None else float(np.degrees(offset)),
            "turned": int(np.isfinite(offsets).sum()),
            "truth_opening_to_short_side_deg_of_grasps": [
                t for t, r in zip(truth, records, strict=True) if r["truth"]["grasp"]
            ],
        },
        placement_region=setting.region(),
    )

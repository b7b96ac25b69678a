"""The grasp paper's experiments (§VI, Figs. 3–5), on the ``grasp`` scenario.

- ``grasp-reach``: reach practice with the Palmar reflex on and the gripper fully open
  (PRACTICE_OPENING), the baseline reach of §IV, until the agent has perceived
  SOURCE_GRASPS accidental grasps (or ``--trials`` trials). The agent learns its camera's
  persistent-change threshold a_c from the practice (reach paper Fig. 5's rule).
- ``grasp-openness`` (Experiment 1, Fig. 3): every trajectory that grasped in practice is
  repeated with the opening at 0, 5, ..., 100 %, the trajectory fixed and the block put
  back REPEATS times a few millimetres and degrees off its source's place (``replaced``; in
  a deterministic simulation the block exactly in place would repeat its source); the agent
  adopts the opening that repeated most of them (ties to the wider).
- ``grasp-wrist`` (ours, beyond the paper: its third grasp condition, §V.A): as Experiment 1
  repeats a trajectory at every opening, the ``wrist`` method's reach to each of
  WRIST_PRACTICE placements is repeated with the opening turned to every offset 0, 15,
  ..., 165° from the target's axis; the agent adopts the offset at which it grasped most.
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
from pps_drake.agent.knowledge import AgentFileError, Knowledge
from pps_drake.agent.methods import BY_NAME, GRASP_METHODS
from pps_drake.agent.servo import RETRIES
from pps_drake.agent.state import Task
from pps_drake.experiments import grasp_figures
from pps_drake.experiments.grasp_trial import grasp_placement, grasp_setting, run_grasp_trial
from pps_drake.experiments.parallel import run_jobs
from pps_drake.experiments.results import (
    ExperimentError,
    Identity,
    TrialLog,
    clustered,
    judged,
    judged_by_cluster,
    metric,
    rate_per_minute,
    read_trials,
    write_results,
)
from pps_drake.graph.store import load_graph
from pps_drake.learning.approach import learn_approach
from pps_drake.learning.events import equal_z_threshold, persistent_change
from pps_drake.planning.grasp import APPROACH_FEATURES
from pps_drake.planning.wrist import preferred_offset
from pps_drake.workcell.scenario import ObjectPlacement, Scenario

PRACTICE_OPENING = 1.0
SHIFT_FLOOR = 0.05  # scaled pixels added before the logarithm of a centre's shift
SOURCE_GRASPS = 6
PRACTICE_LIMIT = 300  # trials of practice at most
PRACTICE_BATCH = 10  # practice runs in batches; it stops after the batch with the 6th grasp
OPENINGS = tuple(range(0, 101, 5))  # % (Fig. 3)
# Experiment 1's repeats of each source grasp: the block put back as a person would, a few
# millimetres and degrees off its source's placement (the same re-placements at every
# opening), so that a repeat is a new trial and not its source again.
REPEATS = 3
REPLACE_XY = 0.004  # m, at most from the source's place
REPLACE_YAW = np.radians(3.0)  # rad, at most from the source's yaw
PLACEMENTS = 40
WRIST_PRACTICE = 10  # placements of the wrist practice, each at every offset
WRIST_OFFSETS = tuple(range(0, 180, 15))  # degrees from the target's axis
WRIST_PLACEMENTS = 1000  # its placements' indices start here, apart from Experiment 2's
PAPER = {  # Experiment 2's methods: agent.methods (ours, beyond the paper: no number of its own)
    # The practice is the reach paper's reaching (its 90% reach, §III); the paper gives no
    # rate for its accidental grasps or Palmar bumps (Fig. 4's baseline row is Experiment 2).
    "grasp-reach": {"reach": 0.90, "grasp": None, "palmar_bump": None},
    **{m.name: m.paper_rates() for m in GRASP_METHODS},
    "grasp-wrist": {"reach": None, "grasp": None, "palmar_bump": None},
}
# Fig. 3: no grasp repeats below 70 % open, 17 % at 70 %, every one at 100 %.
PAPER_OPENNESS = {70: 0.17, 100: 1.0} | {o: 0.0 for o in OPENINGS if o < 70}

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


# ----------------------------------------------------------------- outcomes
def perceived(record: dict, threshold: float | None, shift: float | None = None) -> dict:
    """The trial's outcome as the agent perceived it: a grasp (the hand closed and the
    object followed it), a reach (a persistent change in the target's percept: eq. 8's rule
    with its camera's a_c, or its centre moved more than the learned ``shift``; or a grasp;
    without either threshold, only a grasp)."""
    grasp = bool(record.get("perceived_grasp"))
    changed = threshold is not None and persistent_change(record.get("end_iou"), threshold)
    moved = shift is not None and (record.get("end_shift") or 0.0) > shift
    return {"grasp": grasp, "reach": bool(grasp or changed or moved)}


# The final move fixed at planning (not the agent's servo).
PLANNED_FINAL = tuple(m.name for m in GRASP_METHODS if m.final_move != "servo")


def landing_summary(records: list[dict]) -> dict:
    """The experimenter's landing error of the trials that planned a final move
    (``grasp_trial._landing``): the median and quartiles (cm) from the fingertips at the
    final configuration to the target's centre, in 3D and from above."""
    rows = [r["truth"] for r in records if "landing_error_cm" in r["truth"]]
    out: dict = {"n": len(rows)}
    for name, key in (("3d", "landing_error_cm"), ("xy", "landing_error_xy_cm")):
        values = [t[key] for t in rows]
        q25, q50, q75 = (
            (float(v) for v in np.percentile(values, [25, 50, 75])) if rows else [None] * 3
        )
        out[name] = {"median": q50, "quartiles": None if q25 is None else [q25, q75]}
    return out


def _rates(
    records: list[dict], thresholds: tuple, paper: dict, clusters: tuple[list, str] | None = None
) -> dict:
    """Reach, grasp and Palmar bump over ``records``; with ``clusters`` (one cluster per
    record, and the clusters' name), each with its cluster interval as well."""
    n = len(records)
    truth = [r["truth"] for r in records]
    seen = [perceived(r, *thresholds) for r in records]

    def rate(key: str) -> dict:
        t, s = [x[key] for x in truth], [x[key] for x in seen]
        if clusters is None:
            return judged(t, s, paper[key])
        return judged_by_cluster(t, s, *clusters, paper[key])

    bumps = [t["palmar_bump"] for t in truth]
    # The agent has no percept of a Palmar bump of its own: ground truth only.
    palmar = metric(sum(bumps), n, paper=paper["palmar_bump"])
    if clusters is not None:
        palmar["ground_truth"] = clustered(palmar["ground_truth"], bumps, *clusters)
    return {"reach": rate("reach"), "grasp": rate("grasp"), "palmar_bump": palmar}


def attempts_used(record: dict) -> int:
    """The final-edge attempts a trial made: one, and one more for each that ended without
    the reflex holding (``closed-loop``'s ``attempts``, RETRIES more at most)."""
    failed = len(record.get("attempts") or [])
    return min(failed + 1, RETRIES + 1)


def _first_attempt(records: list[dict], thresholds: tuple) -> dict:
    """A grasp on the first final-edge attempt, both ways: a grasp with no attempt before
    it ended without the reflex. The paper's methods make one attempt (it equals their
    ``grasp``); the paper gives no number of its own for it."""
    first = [not r.get("attempts") for r in records]
    truth = [r["truth"]["grasp"] and f for r, f in zip(records, first, strict=True)]
    seen = [perceived(r, *thresholds)["grasp"] and f for r, f in zip(records, first, strict=True)]
    return judged(truth, seen, None)


def attempts_summary(records: list[dict]) -> dict:
    """How many final-edge attempts the trials made: the count of trials at each number,
    and the mean."""
    used = [attempts_used(r) for r in records]
    return {
        "trials_by_attempts": {str(k): used.count(k) for k in range(1, RETRIES + 2)},
        "mean": float(np.mean(used)) if used else None,
        "n": len(used),
    }


def _practice_threshold(records: list[dict]) -> tuple[float | None, str]:
    """a_c from the practice's IOUs (eq. 8's rule): the target before and after each reach,
    and the two looks at it before each reach, which no move can have changed (they make
    the unchanged cluster when most reaches move the target)."""
    looks = [r.get(key) for r in records for key in ("end_iou", "start_iou")]
    ious = np.array([v for v in looks if v is not None])
    try:
        a, low, high = equal_z_threshold(ious)
    except ValueError as e:
        return None, str(e)
    return (
        a,
        f"low cluster {low.mean:.2f} ± {low.std:.2f} (n={low.count}), "
        f"high {high.mean:.2f} ± {high.std:.2f} (n={high.count})",
    )


def _practice_shift(records: list[dict]) -> tuple[float | None, str]:
    """The centre's shift (scaled pixels) beyond which the target has moved, by the same
    rule over the logarithms of the practice's shifts: the two looks before each reach
    (noise alone) and the first look against the last (noise, or a move)."""
    looks = [r.get(key) for r in records for key in ("end_shift", "start_shift")]
    shifts = np.array([v for v in looks if v is not None])
    try:
        a, low, high = equal_z_threshold(np.log(shifts + SHIFT_FLOOR))
    except ValueError as e:
        return None, str(e).replace("IOU values", "centre shifts")
    return (
        float(np.exp(a) - SHIFT_FLOOR),
        f"log shifts: low {low.mean:.2f} ± {low.std:.2f} (n={low.count}), "
        f"high {high.mean:.2f} ± {high.std:.2f} (n={high.count})",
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
    a, fit = _practice_threshold(records)
    shift, shift_fit = _practice_shift(records)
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
    metrics = _rates(records, (a, shift), PAPER["grasp-reach"])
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
    metrics = _rates(records, thresholds, PAPER["grasp-wrist"], by_placement)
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
        rows[m] = _rates(rs, thresholds, PAPER[m])
        for key, value in rows[m].items():
            metrics[f"{m}.{key}"] = value
        metrics[f"{m}.grasp_first"] = _first_attempt(rs, thresholds)
        measures[f"{m}.attempts"] = attempts_summary(rs)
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

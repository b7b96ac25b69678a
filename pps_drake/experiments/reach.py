"""Experiment 4 (reach paper §II.F–G, Figs. 6–8) and the Naive Bayes model of eq. 11.

100 single-object trials, the four objects 25 times each in a seeded order, each at a random
(x, y, θ) on the table region under the Learning Graph. The agent starts at n_1, plans the
whole reach before leaving it (E* from P(Bump | B), Dijkstra with uniform edge cost), and
traverses it forward-back-forward, updating P(Bump | B) from every edge (P_1 of Fig. 6).
Then it fits Gaussian Naive Bayes over the D features of the final edges against its own
judgement of full success, and reports its cross-validated accuracy (paper: 81%).

A trial's records make the knowledge updates, so a resumed batch replays them and goes on.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments.common import (
    experiment_objects,
    fingertips_xy,
    random_placement,
    run_edges,
    setting_for,
)
from pps_drake.experiments.figures import figure_6, rate_bars
from pps_drake.experiments.results import (
    ExperimentError,
    Identity,
    TrialLog,
    check_agent_before,
    judged,
    metric,
    rate_per_minute,
    write_json,
    write_results,
)
from pps_drake.experiments.world import resimulated_if_diverged, trial_world
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.learning.bump_table import BumpTable
from pps_drake.learning.naive_bayes import (
    GaussianNaiveBayes,
    cross_validated_accuracy,
    fit_temperature,
    held_out_log_ratios,
)
from pps_drake.progress import bar as progress_bar
from pps_drake.workcell.scenario import Scenario

PAPER = {"full": 0.65, "partial": 0.08, "either": 0.73, "nb_accuracy": 0.81}
PAPER_PERCEIVED = {"full": 0.67, "partial": 0.16, "either": 0.83}
NB_FOLDS = 10


def outcome(bumps: list[bool]) -> str:
    """'full' (Bump on the final edge only), 'partial' (a Bump on an earlier edge), 'none'."""
    if not bumps:
        return "none"
    if bumps[-1] and not any(bumps[:-1]):
        return "full"
    return "partial" if any(bumps) else "none"


def _learn_from_trial(knowledge: Knowledge, record: dict, k: int = 0) -> None:
    for edge in record["edges"]:
        knowledge.bump_table.record(edge["features"][k], edge["perceived_bump"][k])


@resimulated_if_diverged
def trial(setting, graph: PpsGraph, knowledge: Knowledge, seed: int, trials: int, t: int) -> dict:
    """Trial t of a batch: its object (a seeded order, 25 of each in 100) and placement come
    from the seed alone; the agent plans from n_1 with ``knowledge`` and reaches."""
    objects = experiment_objects(setting)
    order = np.random.default_rng(seed).permutation(np.arange(trials) % len(objects))
    rng = np.random.default_rng([seed, t])
    name = objects[order[t]]
    placement = random_placement(setting, rng, [fingertips_xy(setting, setting.home)], name)
    world = trial_world(
        setting.scenario, graph, knowledge, Task("reach", 1), {name: placement}, setting.home
    )
    edges = run_edges(world, None)
    memory = world.memory()
    return {
        "trial": t,
        "object": name,
        "placement": [placement.x, placement.y, placement.yaw],
        "start_node": setting.home,
        "plan": memory.plan,
        "plan_info": memory.plan_info,
        "final_d": edges[-1]["d"][0] if edges else None,
        "final_features": edges[-1]["features"][0] if edges else None,
        "edges": edges,
        "perceived": outcome([e["perceived_bump"][0] for e in edges]),
        "ground_truth": outcome([e["moved"][0] for e in edges]),
    }


def knowledge_before(out: Path, records: list[dict], t: int) -> Knowledge:
    """The agent as it was when trial t began: the batch's starting agent file with the
    P(Bump | B) updates of trials 0..t-1 replayed."""
    path = out / "agent_before.json"
    if not path.is_file():
        raise ExperimentError(
            f"{path} is missing: --rerun replays a trial from the agent the batch began with, "
            "which the batch keeps there; without it the trial cannot be re-run"
        )
    knowledge = Knowledge.from_dict(json.loads(path.read_text()), path)
    for record in records[:t]:
        _learn_from_trial(knowledge, record)
    return knowledge


def run(
    graph: PpsGraph,
    knowledge: Knowledge,
    trials: int,
    seed: int,
    out: Path,
    scenario: Scenario,
    scenario_name: str,
    progress: bool = True,
    identity: Identity | None = None,
) -> tuple[Knowledge, dict]:
    """Reaches for the objects of ``scenario`` (named ``scenario_name`` in the results).
    ``identity``: what made the folder besides these arguments (``TrialLog``). A folder
    begun before holds the agent its run began with (``agent_before.json``): the run goes
    on from it, once the given agent is found to be that one (or the one the run left)."""
    setting = setting_for(graph, scenario)
    header = {"experiment": "reach", "graph": graph.digest(), "seed": seed, "trials": trials}
    before_path = out / "agent_before.json"
    if not (out / "trials.jsonl").exists():  # a leftover of another run: before the log is made
        check_agent_before(before_path, identity)
    log = TrialLog(out / "trials.jsonl", header, identity)
    check_agent_before(before_path, identity)
    if before_path.exists():
        knowledge = Knowledge.from_dict(json.loads(before_path.read_text()), before_path)
    else:
        write_json(before_path, knowledge.to_dict())
    for record in log.records:
        _learn_from_trial(knowledge, record)
    start = time.perf_counter()
    done_before = len(log.records)
    with progress_bar(trials, done_before, "reach trials", progress) as bar:
        for t in range(done_before, trials):
            log.append(trial(setting, graph, knowledge, seed, trials, t))
            _learn_from_trial(knowledge, log.records[-1])
            bar.update()
    minutes = (time.perf_counter() - start) / 60
    return finish(
        knowledge,
        log.records,
        graph,
        seed,
        out,
        scenario_name,
        rate_per_minute(len(log.records) - done_before, minutes),
    )


def _both(y: np.ndarray) -> bool:
    """Two examples or more of each outcome: what held-out models need."""
    return min(int(np.sum(y)), int(np.sum(~np.asarray(y, bool)))) >= 2


def _naive_bayes(knowledge: Knowledge, records: list[dict], seed: int) -> tuple[dict, dict]:
    """Fits P(Bump | D) (eq. 11) for planning and measures the paper's accuracy.

    The paper's figure (81%) is the 10-fold cross-validated accuracy of a Naive Bayes that
    tells full reaches from the other outcomes by the final edge's D; it is measured the
    same way here. The model the agent plans with is fitted to every move of the practice,
    each edge's D for the target against whether that move Bumped it: eqs. 12–13 ask
    P(Bump | D) of every edge of a trajectory, not only of its last, and a model that has
    seen only final edges takes an earlier edge grazing the target for a safe one. Its
    temperature is fitted to the same moves held out fold by fold, with the P(Bump | B)
    priors it plans with, so that an edge it calls safe is safe as often as it says."""
    usable = [r for r in records if r["final_d"] is not None]
    X = np.array([r["final_d"] for r in usable])
    y = np.array([r["perceived"] == "full" for r in usable])
    moves = [edge for r in records for edge in r["edges"]]
    X_moves = np.array([edge["d"][0] for edge in moves])
    y_moves = np.array([edge["perceived_bump"][0] for edge in moves])
    table = knowledge.bump_table
    info: dict = {}
    if not (len(moves) >= NB_FOLDS and _both(y_moves)):
        info["planning_model"] = {
            "fitted": False,
            "why": f"{len(moves)} moves, {int(np.sum(y_moves))} of them perceived Bumps: "
            f"it needs {NB_FOLDS} moves and 2 of each outcome",
        }
    else:
        # The model it plans with, even where every reach was full and the paper's
        # accuracy below cannot be measured.
        planning = GaussianNaiveBayes.fit(X_moves, y_moves)
        moves_cv = cross_validated_accuracy(X_moves, y_moves, NB_FOLDS, np.random.default_rng(seed))
        move_priors = np.array([table.prior(edge["features"][0]) for edge in moves])
        held_out = held_out_log_ratios(X_moves, y_moves, NB_FOLDS, np.random.default_rng(seed))
        planning.temperature = fit_temperature(held_out, y_moves, move_priors)
        knowledge.naive_bayes = planning
        info["planning_model"] = {
            "trained_on": "every move of the practice: D of the target, perceived Bump",
            "cross_validated_accuracy": moves_cv,
            "temperature": planning.temperature,
            "base_rate_no_bump": float(1.0 - y_moves.mean()),
            "examples": int(len(y_moves)),
            "positives": int(y_moves.sum()),
        }
    if len(usable) < NB_FOLDS or not _both(y):
        info["accuracy_why"] = (
            f"{len(usable)} reaches with a final edge, {int(np.sum(y))} of them perceived full: "
            f"the {NB_FOLDS}-fold accuracy needs {NB_FOLDS} and 2 of each outcome"
        )
        return metric(0, 0, paper=PAPER["nb_accuracy"]), info
    priors = np.array([table.prior(r["final_features"] or ()) for r in usable])
    final_model = GaussianNaiveBayes.fit(X, y)
    predicted_full = final_model.p_bump(X, priors) > 0.5
    cv = cross_validated_accuracy(X, y, NB_FOLDS, np.random.default_rng(seed))
    truth_full = np.array([r["ground_truth"] == "full" for r in usable])
    info = {
        "cross_validated_accuracy": cv,
        "folds": NB_FOLDS,
        "training_accuracy_with_table_priors": float(np.mean(predicted_full == y)),
        "accuracy_against_ground_truth_full": float(np.mean(predicted_full == truth_full)),
        "examples": int(len(y)),
        "positives": int(y.sum()),
        **info,
    }
    return metric(round(cv * len(y)), len(y), paper=PAPER["nb_accuracy"]), info


def finish(
    knowledge: Knowledge,
    records: list[dict],
    graph: PpsGraph,
    seed: int,
    out: Path,
    scenario_name: str,
    trials_per_minute: float | None,
) -> tuple[Knowledge, dict]:
    n = len(records)
    nb_metric, nb_info = _naive_bayes(knowledge, records, seed)
    knowledge.contribute(
        {"experiment": "reach", "seed": seed, "graph": graph.digest(), "trials": n}
    )

    def outcomes(side: str, kind: str) -> list[bool]:
        return [r[side] != "none" if kind == "either" else r[side] == kind for r in records]

    metrics = {
        kind: judged(outcomes("ground_truth", kind), outcomes("perceived", kind), PAPER[kind])
        for kind in ("full", "partial", "either")
    }
    metrics["nb_accuracy"] = nb_metric
    p0 = knowledge.p0 or BumpTable()
    figures = [
        rate_bars(
            {k: {**metrics[k], "paper": PAPER[k]} for k in ("full", "partial", "either")},
            "Experiment 4: reaches (Fig. 8)",
            out / "fig8_reach.png",
        ),
        figure_6(p0, knowledge.bump_table, out / "fig6_p_bump_given_b.png"),
    ]
    results = write_results(
        out,
        experiment="reach",
        scenario=scenario_name,
        graph=graph.digest(),
        graph_kind=graph.info.kind,
        seed=seed,
        trials=n,
        metrics=metrics,
        paper_perceived=PAPER_PERCEIVED,
        naive_bayes=nb_info,
        moves_in_practice=sum(len(r["edges"]) for r in records),
        p1_bump_given_b=knowledge.bump_table.to_dict(),
        trials_per_minute=trials_per_minute,
        figures=[p.name for p in figures],
    )
    return knowledge, {"results": str(results)}

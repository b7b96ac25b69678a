"""Experiments 5 and 6 (reach paper §II.H–I, Fig. 9): reach a target, avoid an obstacle.

25 random two-object environments, two trials each (each object once the target, once the
obstacle). The target is shown to the agent alone at n_1, then the obstacle is put in place
(reach paper §II.C: objects are "observed separately before being observed in the
environment concurrently"). The agent plans T* = argmax P(Both Goals | T) (eq. 15) with its
Naive Bayes model and traverses it. With the Learning Graph this is Experiment 5; with a
Sampled PPS Graph, Experiment 6. The environments depend on the seed alone, so the two
experiments with one seed use identical placements. The agent does not learn between
trials, so they run in ``workers`` processes (``experiments.parallel``) with the same log.
"""

from __future__ import annotations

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
from pps_drake.experiments.figures import rate_bars
from pps_drake.experiments.parallel import run_jobs
from pps_drake.experiments.reach import outcome
from pps_drake.experiments.results import (
    Identity,
    TrialLog,
    check_agent_before,
    judged,
    rate_per_minute,
    write_json,
    write_results,
)
from pps_drake.experiments.world import resimulated_if_diverged, trial_world
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.graph.store import load_graph
from pps_drake.workcell.scenario import Scenario

PAPER = {
    "learning": {"reach": 0.90, "avoid": 0.86, "both": 0.76},
    "sampled": {"reach": 0.90, "avoid": 0.74, "both": 0.68},
}
MIN_APART = 0.10  # m between the two objects' centres


def environments(setting, count: int, seed: int) -> list[dict]:
    """The seeded environments: two different objects and their placements."""
    home_tips = fingertips_xy(setting, setting.home)
    objects = experiment_objects(setting, least=2)
    result = []
    for e in range(count):
        rng = np.random.default_rng([seed, 5, e])
        a, b = rng.choice(len(objects), 2, replace=False)
        pa = random_placement(setting, rng, [home_tips], objects[a])
        pb = random_placement(setting, rng, [home_tips, (pa.x, pa.y)], objects[b])
        while np.hypot(pa.x - pb.x, pa.y - pb.y) < MIN_APART:
            pb = random_placement(setting, rng, [home_tips, (pa.x, pa.y)], objects[b])
        result.append({"objects": [objects[a], objects[b]], "placements": [pa, pb]})
    return result


def set_up(setting, graph: PpsGraph, knowledge: Knowledge, env: dict, role: int, synchronous=True):
    """The trial's world up to the obstacle's placement: the agent has looked at the target
    alone at its sync point, and the obstacle now stands in place. Returns the world and
    (target, obstacle, target placement, obstacle placement). ``synchronous``: whether the
    agent uses synchronous contact (``Task.synchronous``)."""
    target, obstacle = env["objects"][role], env["objects"][1 - role]
    p_target, p_obstacle = env["placements"][role], env["placements"][1 - role]
    world = trial_world(
        setting.scenario,
        graph,
        knowledge,
        Task("reach-avoid", 2, synchronous=synchronous),
        {target: p_target, obstacle: None},
        setting.home,
    )
    status = world.run_until_status_changes(10.0)  # the agent looks at the target alone
    if status.syncs < 1:
        raise RuntimeError("the agent did not reach its sync point")
    world.place(obstacle, p_obstacle)
    return world, (target, obstacle, p_target, p_obstacle)


@resimulated_if_diverged
def trial(
    setting,
    graph: PpsGraph,
    knowledge: Knowledge,
    env: dict,
    e: int,
    role: int,
    synchronous: bool = True,
) -> dict:
    """One trial: object ``role`` of environment e is the target, the other the obstacle."""
    world, (target, obstacle, p_target, p_obstacle) = set_up(
        setting, graph, knowledge, env, role, synchronous
    )
    edges = run_edges(world, None)
    memory = world.memory()
    return {
        "environment": e,
        "role": role,
        "target": target,
        "obstacle": obstacle,
        "placements": {
            target: [p_target.x, p_target.y, p_target.yaw],
            obstacle: [p_obstacle.x, p_obstacle.y, p_obstacle.yaw],
        },
        "plan": memory.plan,
        "plan_info": memory.plan_info,
        "edges": edges,
        "perceived": judge_trial([x["perceived_bump"] for x in edges]),
        "ground_truth": judge_trial([x["moved"] for x in edges]),
    }


_WORKER: dict = {}


def _init_worker(
    graph_path: str, knowledge: dict, seed: int, count: int, scenario: Scenario, synchronous: bool
) -> None:
    graph = load_graph(graph_path, verify=False)
    setting = setting_for(graph, scenario)  # as the parent loaded it, objects in its order
    _WORKER.update(
        graph=graph,
        setting=setting,
        knowledge=Knowledge.from_dict(knowledge),
        environments=environments(setting, count, seed),
        synchronous=synchronous,
    )


def _run_one(e: int, role: int) -> dict:
    w = _WORKER
    env = w["environments"][e]
    return trial(w["setting"], w["graph"], w["knowledge"], env, e, role, w["synchronous"])


def run(
    graph: PpsGraph,
    knowledge: Knowledge,
    trials: int,
    seed: int,
    out: Path,
    scenario: Scenario,
    scenario_name: str,
    progress: bool = True,
    graph_path: Path | None = None,
    workers: int = 1,
    synchronous: bool = True,
    identity: Identity | None = None,
) -> tuple[Knowledge, dict]:
    """Reach and avoid among the objects of ``scenario`` (named ``scenario_name`` in the
    results). ``trials`` is the number of environments (two trials each); with ``workers`` > 1
    (and the graph's ``graph_path``) they run in worker processes. ``synchronous`` off: the
    agent plans without synchronous contact (an ablation; recorded in the log's header).
    ``identity``: what made the folder besides these arguments (``TrialLog``)."""
    setting = setting_for(graph, scenario)
    header = {
        "experiment": "reach-avoid",
        "graph": graph.digest(),
        "seed": seed,
        "environments": trials,
    }
    if not synchronous:
        header["synchronous"] = False
    before_path = out / "agent_before.json"
    if not (out / "trials.jsonl").exists():  # a leftover of another run: before the log is made
        check_agent_before(before_path, identity)
    log = TrialLog(out / "trials.jsonl", header, identity)
    check_agent_before(before_path, identity)
    if not before_path.exists():
        write_json(before_path, knowledge.to_dict())
    jobs = [((e, role), {}) for e in range(trials) for role in (0, 1)]
    start, done_before = time.perf_counter(), len(log.records)
    if workers > 1 and graph_path is None:
        raise ValueError("reach-avoid in worker processes needs the graph's file")
    if workers <= 1:  # this process, on the graph already loaded
        _WORKER.update(
            graph=graph,
            setting=setting,
            knowledge=knowledge,
            environments=environments(setting, trials, seed),
            synchronous=synchronous,
        )
        init, init_args = (lambda: None), ()
    else:
        init = _init_worker
        init_args = (str(graph_path), knowledge.to_dict(), seed, trials, scenario, synchronous)
    run_jobs(jobs, log, workers, init, init_args, _run_one, "reach-avoid trials", progress)
    minutes = (time.perf_counter() - start) / 60
    rate = rate_per_minute(len(log.records) - done_before, minutes)
    return finish(knowledge, log.records, graph, seed, out, scenario_name, rate, synchronous)


def judge_trial(bumps: list[list[bool]]) -> dict[str, bool]:
    """Per trial: reach (target Bumped on the final edge only), avoid (obstacle never
    Bumped), both. Object 0 is the target, 1 the obstacle."""
    reach = outcome([b[0] for b in bumps]) == "full"
    avoid = not any(b[1] for b in bumps)
    return {"reach": reach, "avoid": avoid, "both": reach and avoid}


def finish(
    knowledge, records, graph, seed, out, scenario_name, trials_per_minute, synchronous=True
):
    n = len(records)
    paper = PAPER[graph.info.kind]
    metrics = {
        k: judged(
            [r["ground_truth"][k] for r in records], [r["perceived"][k] for r in records], paper[k]
        )
        for k in ("reach", "avoid", "both")
    }
    number = 5 if graph.info.kind == "learning" else 6
    figure = rate_bars(
        metrics, f"Experiment {number}: reach and avoid (Fig. 9)", out / "fig9_reach_avoid.png"
    )
    knowledge.contribute(
        {"experiment": "reach-avoid", "seed": seed, "graph": graph.digest(), "trials": n}
    )
    results = write_results(
        out,
        experiment="reach-avoid",
        scenario=scenario_name,
        graph=graph.digest(),
        seed=seed,
        trials=n,
        graph_kind=graph.info.kind,
        paper_experiment=number,
        metrics=metrics,
        synchronous=synchronous,
        trials_per_minute=trials_per_minute,
        figures=[figure.name],
    )
    return knowledge, {"results": str(results)}

"""Experiments 2 and 3 (reach paper §II.D–E, Figs. 5–6): random edges with one object.

The agent follows random edges of its graph forward-back-forward with one object in the
scene, recording IOU(O_k(n_i, c), O''_k(n_i, c)) per camera. Afterwards it learns a
threshold a_c per camera by the equal-z-score rule (a camera whose own values do not
separate takes the threshold of all cameras' values pooled), takes a second pass through its
records to find the Bumps (eq. 8, at O'' and after the third move), and tabulates P_0(Bump | B)
over the intersection features B of the edges it followed (eq. 9).

Each edge is one trial of the log: it starts from the arm node and object pose where the
previous one ended (the experimenter stands a knocked object up again somewhere new), so a
resumed run continues exactly where it stopped.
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
from pps_drake.experiments.figures import figure_5, figure_6
from pps_drake.experiments.results import (
    ExperimentError,
    Identity,
    TrialLog,
    judged,
    pose_from_list,
    rate_per_minute,
    write_results,
)
from pps_drake.experiments.world import resimulated_if_diverged, trial_world
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.learning.bump_table import BumpTable, features_of
from pps_drake.learning.events import camera_thresholds, edge_bump
from pps_drake.progress import bar as progress_bar
from pps_drake.workcell.scenario import Scenario

PAPER_EDGES = 72


@resimulated_if_diverged
def trial(
    setting,
    graph: PpsGraph,
    knowledge: Knowledge,
    seed: int,
    t: int,
    name: str,
    previous: dict | None,
) -> dict:
    """Edge t: from where edge t-1 (``previous``) left the arm and the object; a moved
    object is stood up again at a new random place."""
    rng = np.random.default_rng([seed, t])
    node = previous["end_node"] if previous else setting.home
    world = trial_world(
        setting.scenario,
        graph,
        Knowledge(cameras=list(knowledge.cameras)),
        Task("babble", 1, seed=int(rng.integers(2**31))),
        {name: None},
        node,
    )
    if previous and not previous["moved"][0]:
        world.set_pose(name, pose_from_list(previous["poses_after"][name]))
        placement = None
    else:
        placement = random_placement(setting, rng, [fingertips_xy(setting, node)], name, node)
        world.place(name, placement)
    world.simulator.Initialize()
    (edge,) = run_edges(world, 1)
    edge.update(
        trial=t,
        start_node=node,
        end_node=edge["j"],
        object=name,
        placed=None if placement is None else [placement.x, placement.y, placement.yaw],
    )
    return edge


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
    """Babbles in the objects of ``scenario`` (named ``scenario_name`` in the results).
    ``identity``: what made the folder besides these arguments (``TrialLog``)."""
    setting = setting_for(graph, scenario)
    rng = np.random.default_rng(seed)
    objects = experiment_objects(setting)
    name = objects[int(rng.integers(len(objects)))]
    header = {"experiment": "babble", "graph": graph.digest(), "seed": seed, "object": name}
    log = TrialLog(out / "trials.jsonl", header, identity)
    start = len(log.records)
    if start > trials:
        raise ExperimentError(
            f"{log.path} holds a babble of {start} finished edges, more than --trials {trials}; "
            f"rerun with --trials {start} (or more, to extend it), or use another --out"
        )
    clock = time.perf_counter()
    with progress_bar(trials, start, "babble edges", progress) as bar:
        for t in range(start, trials):
            previous = log.records[-1] if log.records else None
            log.append(trial(setting, graph, knowledge, seed, t, name, previous))
            bar.update()
    minutes = (time.perf_counter() - clock) / 60
    rate = rate_per_minute(trials - start, minutes)
    return learn(knowledge, log.records, graph, seed, out, scenario_name, rate)


def learn(
    knowledge: Knowledge,
    records: list[dict],
    graph: PpsGraph,
    seed: int,
    out: Path,
    scenario_name: str,
    trials_per_minute: float | None = None,
) -> tuple[Knowledge, dict]:
    """Thresholds (Fig. 5), the second pass for Bumps (eq. 8), P_0(Bump | B) (Fig. 6)."""
    cameras = sorted(graph.cameras)
    values = {
        c: np.array([r["ious"][0][c] for r in records if r["ious"][0][c] is not None])
        for c in cameras
    }
    thresholds, fits, reasons = camera_thresholds(values)
    perceived = [
        edge_bump(r["ious"][0], (r.get("ious_after") or [None])[0], thresholds) for r in records
    ]
    table = BumpTable()
    for r, bumped in zip(records, perceived, strict=True):
        table.record(r["features"][0], bumped)
    knowledge.thresholds = thresholds
    knowledge.bump_table = table
    knowledge.p0 = BumpTable.from_dict(table.to_dict())
    knowledge.cameras = cameras
    knowledge.contribute(
        {"experiment": "babble", "seed": seed, "graph": graph.digest(), "edges": len(records)}
    )
    moved = [r["moved"][0] for r in records]
    figures = [
        figure_5(values, fits, out / "fig5_thresholds.png"),
        figure_6(knowledge.p0, None, out / "fig6_p_bump_given_b.png"),
    ]
    results = write_results(
        out,
        experiment="babble",
        scenario=scenario_name,
        graph=graph.digest(),
        graph_kind=graph.info.kind,
        seed=seed,
        trials=len(records),
        metrics={
            "bump": judged(moved, perceived),
        },
        thresholds=thresholds,
        threshold_fits=fits,
        thresholds_pooled={c: why for c, why in reasons.items() if c in thresholds},
        thresholds_not_learned={c: why for c, why in reasons.items() if c not in thresholds},
        p0_bump_given_b={
            k: {
                "p": table.p_bump_given_b(features_of(k)),
                "moves": table.moves[k],
            }
            for k in sorted(table.moves)
        },
        paper={"edges": PAPER_EDGES},
        trials_per_minute=trials_per_minute,
        figures=[p.name for p in figures],
    )
    return knowledge, {"results": str(results)}

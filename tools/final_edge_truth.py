"""How well the agent's candidate final edges E* match the geometry, trial by trial.

For the reach-avoid environments of a seed (Experiments 5-6) the agent looks at the target
and plans as in a trial, without moving; the experimenter then checks with the robot's and
the target's collision geometry which edges would actually meet the target. Per trial it
prints how many edges meet it, the size of E* and how many of E* meet it, the same for the
edges of E* with synchronous contact and with synchronous cover
(learning.features.edge_features), whether the planned final edge meets it, and the whole
plan judged by contact (reach: only its final edge meets the target; avoid: no edge meets
the obstacle). An analysis for people: it reads ground truth.

With ``--dump FILE.npz`` it also stores, per set-up, what the agent plans from (every edge's
feature set, synchronous cover and P(Bump | D) for target and obstacle, the start node) and
which edges meet the target and the obstacle, for tools/replay_plans.py.

    python tools/final_edge_truth.py --graph sampled.h5 --agent agent.json --seed 1
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from pps_drake.agent.knowledge import load_knowledge
from pps_drake.experiments.common import setting_for
from pps_drake.experiments.reach_avoid import environments, set_up
from pps_drake.graph.store import load_graph
from pps_drake.learning.bump_table import key
from pps_drake.learning.edge_index import EdgeIndex
from pps_drake.learning.features import SYNCHRONOUS, SYNCHRONOUS_COVER
from pps_drake.planning.reach import candidate_final_edges
from pps_drake.planning.reach_avoid import final_covers, p_bump_of_edges
from pps_drake.workcell.experimenter import edges_touching
from pps_drake.workcell.scenario import LoadScenario


def trial_row(setting, graph, knowledge, env: dict, e: int, role: int, dump=None) -> dict:
    """One set-up's row; with ``dump`` (a dict) also fills in the arrays for --dump."""
    world, (target, obstacle, p_target, p_obstacle) = set_up(setting, graph, knowledge, env, role)
    world.advance(0.05)  # the second look and plan
    memory = world.memory()
    views = memory.objects[0]
    index = EdgeIndex.of(graph)
    b = index.features(views)
    e_star = candidate_final_edges(b, knowledge.bump_table)
    touching = edges_touching(setting.scenario, graph.q, graph.edges, target, p_target)
    synchronous = [k for k in e_star if SYNCHRONOUS in b[k]]
    cover = [k for k in e_star if SYNCHRONOUS_COVER in b[k]]
    plan = memory.plan
    last = plan[-1] if plan else None
    meets_obstacle = edges_touching(setting.scenario, graph.q, graph.edges, obstacle, p_obstacle)
    early = any(touching[k] for k in plan[:-1])
    if dump is not None and plan:
        model, table = knowledge.naive_bayes, knowledge.bump_table
        cameras = knowledge.cameras or sorted(graph.cameras)
        covers = final_covers(index, range(graph.num_edges), views, b)
        dump.update(
            features=np.array([key(x) for x in b]),
            cover=np.array([covers[k] for k in range(graph.num_edges)] if covers else []),
            p_target=p_bump_of_edges(index, views, model, table, cameras, b),
            p_obstacle=p_bump_of_edges(index, memory.objects[1], model, table, cameras),
            start=np.array(int(graph.edges[plan[0], 0])),
            plan=np.array(plan),
            touching=touching,
            meets_obstacle=meets_obstacle,
        )
    return {
        "environment": e,
        "role": role,
        "target": target,
        "touching": int(touching.sum()),
        "e_star": len(e_star),
        "e_star_touching": int(touching[e_star].sum()),
        "synchronous": len(synchronous),
        "synchronous_touching": int(touching[synchronous].sum()),
        "cover": len(cover),
        "cover_touching": int(touching[cover].sum()),
        "final_edge": last,
        "final_touches": None if last is None else bool(touching[last]),
        "path": len(plan),
        "early_touches": bool(early),
        "path_touches_obstacle": bool(meets_obstacle[plan].any()) if plan else False,
        # The plan judged by geometry: the final edge meets the target, no earlier one does,
        # and no edge meets the obstacle: contact, where Fig. 9 counts motion.
        "geometric_reach": bool(last is not None and touching[last] and not early),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", required=True)
    parser.add_argument("--agent", required=True)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--environments", type=int, default=10)
    parser.add_argument("--out", help="JSON lines, one per trial")
    parser.add_argument("--dump", help="NPZ of what the agent plans from, per set-up")
    args = parser.parse_args()
    graph = load_graph(args.graph)
    knowledge = load_knowledge(args.agent)
    setting = setting_for(graph, LoadScenario("reach"))  # the reach scenario's objects, in order
    rows, arrays = [], {"graph": np.array(graph.digest())}
    for e, env in enumerate(environments(setting, args.environments, args.seed)):
        for role in (0, 1):
            dump = {} if args.dump else None
            rows.append(trial_row(setting, graph, knowledge, env, e, role, dump))
            print(json.dumps(rows[-1]), flush=True)
            arrays.update({f"{e}/{role}/{name}": value for name, value in (dump or {}).items()})
    if args.out:
        with open(args.out, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
    if args.dump:
        np.savez_compressed(args.dump, **arrays)

    def total(field: str) -> int:
        return sum(r[field] for r in rows)

    hit = [r["final_touches"] for r in rows if r["final_touches"] is not None]
    print(f"planned final edge meets the target: {sum(hit)}/{len(hit)} trials")
    print(f"edges of E* that meet it: {total('e_star_touching')}/{total('e_star')}")
    print(
        f"of those with synchronous contact: {total('synchronous_touching')}/{total('synchronous')}"
    )
    print(f"of those with synchronous cover: {total('cover_touching')}/{total('cover')}")
    print(f"trials where no edge meets it: {sum(r['touching'] == 0 for r in rows)}")
    reach = sum(r["geometric_reach"] for r in rows)
    avoid = sum(not r["path_touches_obstacle"] for r in rows)
    both = sum(r["geometric_reach"] and not r["path_touches_obstacle"] for r in rows)
    print(f"by geometry, reach / avoid / both: {reach} / {avoid} / {both} of {len(rows)}")
    print(f"mean path length: {np.mean([r['path'] for r in rows]):.1f} edges")


if __name__ == "__main__":
    main()

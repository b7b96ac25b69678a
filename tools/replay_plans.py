"""Replays the agent's reach-avoid planner over dumped set-ups, under other settings of its
cover preference, and judges each plan by contact.

The set-ups are those of ``tools/final_edge_truth.py --dump FILE.npz`` (what the agent
planned from at n_1, and which edges meet the target and the obstacle). For each setting,
E* (§II.F) and T* (eq. 15, planning.reach.best_trajectory) are found again from the dumped
feature sets and P(Bump | D), with near-ties broken by synchronous cover within the given
tolerance (the agent's is 0.9) or not at all; each plan is judged by contact (reach: only
its final edge meets the target; avoid: no edge meets the obstacle). At the agent's own
setting the replay must give the plans the agent made, which it counts. An analysis for
people: it reads ground truth.

    python tools/replay_plans.py DUMP.npz --graph sampled.h5 --agent agent.json \\
        --tolerance 0.9 0.7 0.5 --no-preference
"""

from __future__ import annotations

import argparse

import numpy as np

from pps_drake.agent.knowledge import load_knowledge
from pps_drake.graph.store import load_graph
from pps_drake.learning.bump_table import features_of
from pps_drake.planning.reach import best_trajectory, candidate_final_edges


def set_ups(dump) -> list[dict]:
    """The dumped set-ups, each a dict of its arrays by name ("3/1/p_target" -> "p_target")."""
    fields: dict[str, dict] = {}
    for name in dump.files:
        if "/" in name:
            prefix, field = name.rsplit("/", 1)
            fields.setdefault(prefix, {})[field] = dump[name]
    return [fields[prefix] for prefix in sorted(fields)]


def replan(setup: dict, topology, edges, table, tolerance: float | None) -> list[int]:
    """T* as the agent finds it, with the cover preference at ``tolerance`` (None: off)."""
    features = [features_of(k) for k in setup["features"]]
    final = candidate_final_edges(features, table)
    cover, preference = None, {}
    if tolerance is not None and len(setup["cover"]):
        cover = {e: float(setup["cover"][e]) for e in final}
        preference = {"tolerance": tolerance}
    trajectory, _ = best_trajectory(
        topology,
        int(setup["start"]),
        final,
        edges,
        setup["p_target"],
        [setup["p_obstacle"]],
        cover,
        **preference,
    )
    return trajectory


def judge(setup: dict, plan: list[int]) -> tuple[bool, bool]:
    """(reach, avoid) by contact."""
    touching, obstacle = setup["touching"], setup["meets_obstacle"]
    reach = bool(plan) and bool(touching[plan[-1]]) and not touching[plan[:-1]].any()
    return reach, not obstacle[plan].any()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dump")
    parser.add_argument("--graph", required=True, help="the graph the dump was made in")
    parser.add_argument("--agent", required=True, help="the agent file the dump was made with")
    parser.add_argument("--tolerance", type=float, nargs="+", default=[0.9])
    parser.add_argument("--no-preference", action="store_true", help="also without cover")
    args = parser.parse_args()
    dump = np.load(args.dump)
    graph = load_graph(args.graph)
    if str(dump["graph"]) != graph.digest():
        raise SystemExit(f"{args.dump}: made in another graph than {args.graph}")
    table = load_knowledge(args.agent).bump_table
    topology, rows = graph.to_networkx(), set_ups(dump)
    settings = [*args.tolerance, *([None] if args.no_preference else [])]
    for tolerance in settings:
        plans = [replan(s, topology, graph.edges, table, tolerance) for s in rows]
        reach, avoid = np.array([judge(s, p) for s, p in zip(rows, plans, strict=True)]).T
        same = sum(list(p) == list(s["plan"]) for s, p in zip(rows, plans, strict=True))
        name = "no preference" if tolerance is None else f"tolerance {tolerance}"
        print(
            f"{name}: reach / avoid / both by contact {reach.sum()} / {avoid.sum()} / "
            f"{(reach & avoid).sum()} of {len(rows)}; plans as the agent made them: {same}"
        )


if __name__ == "__main__":
    main()

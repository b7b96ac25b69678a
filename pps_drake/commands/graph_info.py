"""``pps-drake graph-info``: a graph file's nodes, edges, degrees, cameras, seed, digest,
and for a grasp graph how local it is (grasp paper §V.C)."""

from __future__ import annotations

import json

import numpy as np

from pps_drake.commands.args import add_command, output_file


def add(commands) -> None:
    info = add_command(commands, "graph-info", help="describe a graph file")
    info.add_argument("file", help="graph file (.h5) from build-graph")
    info.add_argument("--json", action="store_true", help="one JSON object")
    info.add_argument("--plot", metavar="PNG", help="draw the nodes like the reach paper's Fig. 2")
    info.set_defaults(run=run)


def run(args) -> int:
    from pps_drake.graph.statistics import graph_statistics
    from pps_drake.graph.store import load_graph

    if args.plot:
        output_file(args.plot, "--plot", ".png")
    graph = load_graph(args.file)
    components = graph.components()
    info = {
        "file": str(args.file),
        "kind": graph.info.kind,
        "nodes": graph.num_nodes,
        "edges": graph.num_edges,
        "dropped_edges": graph.info.dropped_edges,
        "degree": graph.degree_stats(),
        # Edges taken both ways; a plan starts in the largest (PpsGraph.nearest_connected_node).
        "components": len(components),
        "largest_component": len(components[0]) if components else 0,
        "cameras": sorted(graph.cameras),
        # Whether edges carry when in the move each pixel was covered (synchronous contact).
        "moments": all(p.moments is not None for p in graph.cameras.values()),
        "seed": graph.info.seed,
        "settings": _applicable_settings(graph.info.kind, graph.info.settings),
        "sampled": graph.info.sampled,
        "degree_histogram": np.bincount(graph.out_degrees()).tolist(),
        "versions": graph.info.versions,
        "digest": graph.digest(),
        **graph_statistics(graph),
    }
    if "n_j" in info:
        info["radius"] = graph.info.settings.get("radius")
    if args.plot:
        from pps_drake.report.graph_figure import plot_graph

        info["plot"] = str(plot_graph(graph, args.plot))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        degree = info["degree"]
        print(f"{args.file}: {info['kind']} PPS Graph")
        print(f"  nodes          {info['nodes']}")
        print(f"  directed edges {info['edges']} ({info['dropped_edges']} dropped in collision)")
        print(
            f"  out-degree     min {degree['min']}, mean {degree['mean']:.2f}, max {degree['max']}"
        )
        print(
            f"  edge length    median {_rad(info['median_edge_rad'])}; nearest node: "
            f"median {_rad(info['median_nearest_rad'])}"
        )
        print(
            f"  components     {info['components']} (the largest {info['largest_component']}"
            " nodes: plans start in it)"
        )
        print(f"  cameras        {', '.join(info['cameras'])}")
        print(f"  moments        {_moments_text(info['moments'], graph.info.settings)}")
        seed = info["seed"] if info["kind"] == "sampled" else "none (recorded poses)"
        print(f"  seed           {seed}")
        if info["sampled"]:
            s = info["sampled"]
            share = s["kept"] / s["collision_free"] if s["collision_free"] else 0.0
            print(
                f"  sampling       {s['drawn']} drawn, {s['collision_free']} collision free, "
                f"{s['kept']} kept ({100 * share:.1f}% of the free)"
            )
            if "near" in s:
                print(f"  near surface   {s['near']} of the kept see the hand near a surface")
        degrees = ", ".join(f"{d}: {n}" for d, n in enumerate(info["degree_histogram"]) if n)
        print(f"  degrees        {degrees}")
        if "n_j" in info:
            if info["radius"] is not None:
                print(f"  radius         {info['radius']} rad")
            print(f"  valid depth    {info['valid_depth_nodes']} nodes")
            print(f"  |N_J|          {info['n_j']} ({info['n_j_rule']})")
            ratio = info["jacobian_error_ratio"]
            ratio_text = (
                "undefined (no node of N_J has 8 neighbours)"
                if ratio is None
                else (f"{ratio:.2f} (median held-out error of Ĵ over the motion, grasp §V.C)")
            )
            print(f"  Ĵ error ratio  {ratio_text}")
        print(f"  settings       {json.dumps(info['settings'], sort_keys=True)}")
        print(f"  digest         {info['digest']}")
        if args.plot:
            print(f"  plot           {info['plot']}")
    return 0


def _rad(value: float | None) -> str:
    return "none" if value is None else f"{value:.2f} rad"


def _applicable_settings(kind: str, settings: dict) -> dict:
    """The build settings that made this kind of graph: the Learning Graph's nodes, edges
    and seedless recorded poses take none of the sampled graph's nodes, k, radius,
    sampling or frame step; a sampled graph's edges come by k or by radius, not both; the
    frame step and arm moments belong to exact swept regions."""
    drop = {"kind", "seed"}  # shown on their own lines
    if kind == "learning":
        drop |= {"nodes", "k", "radius", "sampling", "frame_step", "sigma"}
    else:
        drop |= {"k"} if settings.get("radius") else {"radius"}
    if settings.get("swept") != "exact":
        drop |= {"frame_step", "arm_moments"}
    if settings.get("sampling") != "natural-near-surface":
        drop |= {"sigma"}
    return {key: value for key, value in settings.items() if key not in drop}


def _moments_text(moments: bool, settings: dict) -> str:
    if moments:
        return "yes"
    swept = settings.get("swept")
    if swept == "hull":
        return "not built (hull swept regions)"
    if swept == "none":
        return "not built (no swept regions)"
    return "no (built before them)"

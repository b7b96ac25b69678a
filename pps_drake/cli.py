"""The ``pps-drake`` command."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from pps_drake.scenario import LoadScenario, ScenarioError


def _sim(args: argparse.Namespace) -> int:
    from pps_drake.sim import RunScriptedSimulation

    scenario = LoadScenario(args.scenario, overrides=args.set)
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    start = time.perf_counter()
    written = RunScriptedSimulation(scenario, args.duration, Path(args.out), meshcat)
    elapsed = time.perf_counter() - start
    for path in written:
        print(path)
    print(f"simulated {args.duration:g} s in {elapsed:.1f} s wall time", file=sys.stderr)
    if meshcat is not None and sys.stdin.isatty():
        input("Meshcat stays up until you press Enter. ")
    return 0


def _build_graph(args: argparse.Namespace) -> int:
    from pps_drake.graph.build import build_graph, for_scenario

    scenario = LoadScenario(args.scenario, overrides=args.set)
    settings = for_scenario(
        scenario,
        kind=args.kind,
        nodes=args.nodes,
        k=args.k,
        radius=args.radius,
        swept=args.swept,
        seed=args.seed,
        sampling=args.sampling,
        arm_moments=args.arm_moments,
        frame_step=args.frame_step,
    )
    report = build_graph(scenario, settings, args.out, resume=args.resume, jobs=args.jobs)
    print(f"wrote {report.path}: {report.nodes} nodes, {report.edges} directed edges")
    if report.dropped_edges:
        print(f"dropped {report.dropped_edges} directed edges the collision checker rejected")
    print(f"digest {report.digest}")
    print(f"{'stage':<26} {'seconds':>9} {'items/s':>9}")
    for stage, seconds in report.seconds.items():
        rate = report.items_per_second.get(stage)
        print(f"{stage:<26} {seconds:9.2f} {rate:9.1f}" if rate else f"{stage:<26} {seconds:9.2f}")
    return 0


def _graph_info(args: argparse.Namespace) -> int:
    from pps_drake.graph.store import load_graph

    graph = load_graph(args.file)
    info = {
        "file": str(args.file),
        "kind": graph.info.kind,
        "nodes": graph.num_nodes,
        "edges": graph.num_edges,
        "dropped_edges": graph.info.dropped_edges,
        "degree": graph.degree_stats(),
        "cameras": sorted(graph.cameras),
        # Whether edges carry when in the move each pixel was covered (synchronous contact).
        "moments": all(p.moments is not None for p in graph.cameras.values()),
        "seed": graph.info.seed,
        "settings": graph.info.settings,
        "sampled": graph.info.sampled,
        "degree_histogram": np.bincount(graph.out_degrees()).tolist(),
        "versions": graph.info.versions,
        "digest": graph.digest(),
    }
    depth = [c for c, p in graph.cameras.items() if p.hand_centre is not None]
    if depth:
        from pps_drake.planning.grasp import MIN_NEIGHBOURS, jacobian_nodes

        centres = graph.cameras[depth[0]].hand_centre
        n_j = jacobian_nodes(graph.q, centres, graph.neighbours, graph.num_nodes)
        info["radius"] = graph.info.settings.get("radius")
        info["valid_depth_nodes"] = int(np.isfinite(centres).all(axis=1).sum())
        info["n_j"] = len(n_j)
        info["n_j_rule"] = f"at least {MIN_NEIGHBOURS} neighbours and valid depth (grasp §V.C)"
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
        print(f"  cameras        {', '.join(info['cameras'])}")
        print(f"  moments        {'yes' if info['moments'] else 'no (built before them)'}")
        print(f"  seed           {info['seed']}")
        if info["sampled"]:
            s = info["sampled"]
            share = s["kept"] / s["collision_free"] if s["collision_free"] else 0.0
            print(
                f"  sampling       {s['drawn']} drawn, {s['collision_free']} collision free, "
                f"{s['kept']} kept ({100 * share:.1f}% of the free)"
            )
        degrees = ", ".join(f"{d}: {n}" for d, n in enumerate(info["degree_histogram"]) if n)
        print(f"  degrees        {degrees}")
        if "n_j" in info:
            print(f"  radius         {info['radius']} rad")
            print(f"  valid depth    {info['valid_depth_nodes']} nodes")
            print(f"  |N_J|          {info['n_j']} ({info['n_j_rule']})")
        print(f"  settings       {json.dumps(info['settings'], sort_keys=True)}")
        print(f"  digest         {info['digest']}")
        if args.plot:
            print(f"  plot           {info['plot']}")
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from pps_drake.experiments.run import run_experiment

    start = time.perf_counter()
    from pps_drake.experiments.run import GRASP_EXPERIMENTS

    grasp = args.name in GRASP_EXPERIMENTS
    scenario = args.scenario or ("grasp" if grasp else "reach")
    workers = args.workers or (os.cpu_count() or 1 if grasp else 1)
    summary = run_experiment(
        args.name,
        scenario,
        args.graph,
        args.agent,
        args.trials,
        args.seed,
        Path(args.out),
        args.rerun,
        workers=workers,
        method=args.method,
    )
    minutes = (time.perf_counter() - start) / 60
    for line in summary:
        print(line)
    print(f"{minutes:.1f} min wall time", file=sys.stderr)
    return 0


def _pool(args: argparse.Namespace) -> int:
    from pps_drake.experiments.results import pool_results

    runs = []
    for path in args.results:
        try:
            runs.append((path, json.loads(Path(path).read_text())))
        except (OSError, json.JSONDecodeError) as e:
            print(f"pps-drake: error: {path}: {e}", file=sys.stderr)
            return 2
    try:
        pooled = pool_results(runs)
    except ValueError as e:
        print(f"pps-drake: error: {e}", file=sys.stderr)
        return 2
    except KeyError as e:
        print(f"pps-drake: error: a metric of these results lacks the key {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(pooled, indent=2))
        return 0

    def percent(rate):
        return "–" if rate is None else f"{100 * rate:.0f}%"

    number = pooled["paper_experiment"]
    title = pooled["experiment"] + (f" (paper's Experiment {number})" if number else "")
    print(f"{title}, {pooled['runs']} runs; ground truth pooled [95% Wilson interval] (perceived)")
    for name, m in pooled["metrics"].items():
        gt, seen = m["ground_truth"], m["perceived"]
        low, high = gt["ci95"] or (None, None)
        line = f"  {name:<12} paper {percent(m['paper']):>4}  {gt['count']}/{gt['n']} "
        line += f"{percent(gt['rate'])} [{percent(low)}, {percent(high)}]"
        line += f" ({percent(seen['rate'])})" if seen else ""
        runs_text = ", ".join(f"{r['seed']}: {percent(r['rate'])}" for r in m["runs"].values())
        print(f"{line}  by seed {runs_text}")
    return 0


def _positive_float(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pps-drake",
        description="The Peri-Personal Space Graph on a simulated Baxter (Drake).",
    )
    commands = parser.add_subparsers(dest="command", required=True)
    sim = commands.add_parser(
        "sim", help="simulate the workcell through a scripted arm motion and save camera images"
    )
    sim.add_argument(
        "--scenario", default="reach", help="built-in name (reach, grasp) or YAML file"
    )
    sim.add_argument(
        "--set", metavar="YAML", help="YAML overrides, e.g. 'objects: {green_cube: {}}'"
    )
    sim.add_argument("--duration", type=_positive_float, default=2.0, help="simulated seconds")
    sim.add_argument("--out", required=True, help="folder for the PNG images")
    sim.add_argument("--meshcat", action="store_true", help="serve Meshcat and print its URL")
    sim.set_defaults(run=_sim)

    build = commands.add_parser("build-graph", help="build a PPS Graph (reach paper §II.A-B)")
    build.add_argument("--scenario", default="reach", help="built-in name or YAML file")
    build.add_argument("--set", metavar="YAML", help="YAML scenario overrides")
    build.add_argument("--kind", choices=["sampled", "learning"], default="sampled")
    # Unset flags take the scenario's own graph (Scenario.graph: reach 1001 nodes, k = 5,
    # uniform, exact swept regions; grasp 3000 nodes by radius, hand in view, none).
    build.add_argument(
        "--nodes", type=int, help="nodes of a sampled graph (default: the scenario's)"
    )
    build.add_argument(
        "--k", type=int, help="join each node to its k nearest neighbours (default: the scenario's)"
    )
    build.add_argument(
        "--radius", type=float, help="join nodes closer than this (rad) instead of k-NN"
    )
    build.add_argument(
        "--swept",
        choices=["exact", "hull", "none"],
        help="the gripper's swept regions: rendered frames, the endpoints' hull, or none "
        "(default: the scenario's)",
    )
    build.add_argument(
        "--sampling",
        choices=["uniform", "hand-in-view", "hand-in-every-view"],
        help="uniform within the joint limits, or only where some camera (every camera) "
        "sees the gripper (default: the scenario's)",
    )
    build.add_argument(
        "--arm-moments",
        action="store_true",
        help="also keep when the rest of the arm covered each pixel (--swept exact); the "
        "agent then tells moves that meet an object with the arm (feature arm_contact)",
    )
    build.add_argument(
        "--frame-step",
        type=_positive_float,
        help="rad between the rendered frames of a sampled graph's moves (--swept exact; "
        "default graph.percepts.FRAME_STEP)",
    )
    build.add_argument("--seed", type=int, default=0)
    build.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    build.add_argument("--out", required=True, help="graph file (.h5) to write")
    build.add_argument("--resume", action="store_true", help="finish an interrupted build")
    build.set_defaults(run=_build_graph)

    experiment = commands.add_parser(
        "experiment",
        help="run one of the papers' experiments",
        description="Reach paper: babble -> reach -> reach-avoid. Grasp paper: grasp-reach "
        "(practice until 6 grasps) -> grasp-openness (Experiment 1) -> grasp (Experiment 2). "
        "Rerunning a command into the same --out resumes it.",
    )
    experiment.add_argument(
        "name",
        choices=["babble", "reach", "reach-avoid", "grasp-reach", "grasp-openness", "grasp"],
    )
    experiment.add_argument(
        "--scenario", help="built-in name or YAML file (default: grasp for grasp-*, else reach)"
    )
    experiment.add_argument(
        "--method",
        choices=["baseline", "cosine", "cosine-jacobian", "cosine-servo", "all"],
        default="all",
        help="grasp: the final-edge method(s) of Experiment 2",
    )
    experiment.add_argument(
        "--workers",
        type=int,
        help="processes for independent trials (grasp experiments; default one per core); "
        "the reach paper's experiments run in order",
    )
    experiment.add_argument("--graph", required=True, help="graph file from build-graph")
    experiment.add_argument("--agent", required=True, help="agent file (JSON), read and extended")
    experiment.add_argument("--trials", type=int, help="trials (default: the paper's number)")
    experiment.add_argument("--seed", type=int, default=0)
    experiment.add_argument("--out", required=True, help="folder for results.json, figures, log")
    experiment.add_argument(
        "--rerun", type=int, metavar="N", help="run trial N of the log in --out again"
    )
    experiment.set_defaults(run=_experiment)

    pool = commands.add_parser(
        "pool", help="pool several runs of one experiment (e.g. one per seed) into one sample"
    )
    pool.add_argument("results", nargs="+", help="results.json files of one experiment")
    pool.add_argument("--json", action="store_true", help="one JSON object")
    pool.set_defaults(run=_pool)

    info = commands.add_parser("graph-info", help="describe a graph file")
    info.add_argument("file")
    info.add_argument("--json", action="store_true", help="one JSON object")
    info.add_argument("--plot", metavar="PNG", help="draw the nodes like the reach paper's Fig. 2")
    info.set_defaults(run=_graph_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from pps_drake.agent.knowledge import AgentFileError
    from pps_drake.graph.build import BuildError
    from pps_drake.graph.store import GraphFileError

    try:
        return args.run(args)
    except (ScenarioError, BuildError, GraphFileError, AgentFileError) as e:
        print(f"pps-drake: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        again = "rerun the same command" if args.command == "experiment" else "add --resume"
        print(f"pps-drake: interrupted; finished work is kept ({again} to resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

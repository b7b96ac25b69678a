"""The ``pps-drake`` command."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from pps_drake.scenario import LoadScenario


class UsageError(ValueError):
    """A command given what it cannot use (a file where a folder belongs, ...)."""


def _output_folder(path: str, flag: str = "--out") -> Path:
    """``path`` as a folder to write into: not a file, nor inside one."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path}: is a file; expected a folder to write into")
    _no_file_above(path, flag)
    _can_write(path, flag, folder=True)
    return path


def _can_write(path: Path, flag: str, folder: bool = False) -> None:
    from pps_drake.files import unwritable

    why = unwritable(path, folder)
    if why:
        raise UsageError(f"{flag} {path}: {why}")


def _output_file(path: str, flag: str, suffix: str | None = None) -> Path:
    """``path`` as a file to write: not a folder, nor inside a file; ``suffix`` its type."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a folder; expected a file name")
    if suffix and path.suffix.lower() != suffix:
        raise UsageError(f"{flag} {path}: expected a {suffix} file name")
    _no_file_above(path, flag)
    _can_write(path, flag)
    return path


def _no_file_above(path: Path, flag: str) -> None:
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{flag} {path}: {parent} is a file, not a folder")
            return


def _sim(args: argparse.Namespace) -> int:
    from pps_drake.sim import RunScriptedSimulation

    _output_folder(args.out)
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

    _output_file(args.out, "--out")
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
        sigma=args.sigma,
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
    from pps_drake.graph.statistics import graph_statistics
    from pps_drake.graph.store import load_graph

    if args.plot:
        _output_file(args.plot, "--plot", ".png")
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


def _experiment(args: argparse.Namespace) -> int:
    _output_folder(args.out)
    start = time.perf_counter()
    from pps_drake.experiments.run import GRASP_EXPERIMENTS, run_experiment

    grasp = args.name in GRASP_EXPERIMENTS
    scenario = args.scenario or ("grasp" if grasp else "reach")
    parallel = grasp or args.name == "reach-avoid"  # independent trials
    workers = args.workers or (os.cpu_count() or 1 if parallel else 1)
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
        synchronous=not args.without_synchronous,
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
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise UsageError(f"{path}: {e}") from None
    try:
        pooled = pool_results(runs, mixed_graphs=args.mixed_graphs)
    except ValueError as e:
        raise UsageError(str(e)) from None
    except (KeyError, TypeError) as e:
        raise UsageError(f"a metric of these results lacks the key {e}") from None
    if args.json:
        print(json.dumps(pooled, indent=2))
        return 0

    def percent(rate):
        return "–" if rate is None else f"{100 * rate:.0f}%"

    number = pooled["paper_experiment"]
    title = pooled["experiment"] + (f" (paper's Experiment {number})" if number else "")
    print(f"{title}, {pooled['runs']} runs; ground truth pooled [95% Wilson interval] (perceived)")
    if len(pooled["graph_kinds"]) > 1:
        print(f"  pooled over graphs of kinds {', '.join(pooled['graph_kinds'])} (--mixed-graphs)")
    for name, m in pooled["metrics"].items():
        gt, seen = m["ground_truth"], m["perceived"]
        low, high = gt["ci95"] or (None, None)
        line = f"  {name:<12} paper {percent(m['paper']):>4}  {gt['count']}/{gt['n']} "
        line += f"{percent(gt['rate'])} [{percent(low)}, {percent(high)}]"
        line += f" ({percent(seen['rate'])})" if seen else ""
        runs_text = ", ".join(f"{r['seed']}: {percent(r['rate'])}" for r in m["runs"].values())
        print(f"{line}  by seed {runs_text}")
    return 0


def _positive_float(unit: str):
    """An argparse type: a finite number above 0 (of ``unit``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"expected a positive number of {unit}, got {text}")
        return value

    return parse


def _whole(least: int, what: str):
    """An argparse type: a whole number of at least ``least``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = least - 1
        if value < least:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


_count = _whole(1, "a whole number of at least 1")
_non_negative = _whole(0, "a whole number of at least 0")


def _seed_list(text: str) -> list[int]:
    """An argparse type: seeds separated by commas, each a whole number of at least 0,
    none twice."""
    if any(not part.strip() for part in text.split(",")):
        raise argparse.ArgumentTypeError(f"an empty seed in {text!r}; expected e.g. 1,2,3")
    seeds = [_non_negative(part.strip()) for part in text.split(",")]
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"a seed is given twice in {text!r}")
    return seeds


def _replay(args: argparse.Namespace) -> int:
    from pps_drake.agent.knowledge import load_knowledge
    from pps_drake.experiments.replay import replay
    from pps_drake.graph.store import load_graph

    html = _output_file(args.html, "--html", ".html")
    scenario = LoadScenario(args.scenario) if args.scenario else None
    knowledge = load_knowledge(args.agent) if args.agent else None
    graph = load_graph(args.graph)
    path, agree = replay(graph, Path(args.dir), args.trial, html, scenario, knowledge)
    verdict = "agrees with" if agree else "differs from"
    print(f"trial {args.trial} re-run into {path}; it {verdict} the logged trial")
    print(f"recording: {html} (open it in a browser)")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from pps_drake.reproduce import FULL, PAPERS, QUICK, ReproduceError, reproduce

    out = _output_folder(args.out)
    papers = PAPERS if args.paper == "both" else (args.paper,)
    scale = QUICK if args.quick else FULL
    try:
        report = reproduce(
            out, papers, args.seeds, scale, args.workers, engine=args.engine, scenario=args.scenario
        )
    except ReproduceError as e:  # a folder of another run's settings, no Ray
        raise UsageError(str(e)) from None
    print(f"report: {report} and {report.with_suffix('.html')}")
    steps = json.loads((out / "steps.json").read_text())["steps"]
    failed = [key for key, entry in steps.items() if entry["outcome"] != "done"]
    if failed:
        print(f"{len(failed)} step(s) failed: {', '.join(failed)}; rerun to retry them")
        return 1
    return 0


# Defaults named in --help, kept here rather than imported (importing them would load the
# renderer on every command); tests/test_cli_errors.py checks them against their sources.
FRAME_STEP = 0.1  # graph.percepts.FRAME_STEP
WRIST_OFFSETS = tuple(range(0, 180, 15))  # experiments.grasp.WRIST_OFFSETS
TRIALS = {  # experiments.run.DEFAULT_TRIALS and experiments.grasp's counts
    "babble": 72,
    "reach": 100,
    "reach-avoid": 25,
    "grasp-reach": 300,
    "grasp-reach-grasps": 6,
    "grasp": 40,
    "grasp-wrist": 10,
}


def _version() -> str:
    """pps-drake's version, with the Drake and Python it runs on."""
    from importlib.metadata import PackageNotFoundError, version

    from pps_drake import __version__

    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "unknown"
    return f"pps-drake {__version__} (drake {drake}, Python {sys.version.split()[0]})"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pps-drake",
        description="The Peri-Personal Space Graph on a simulated Baxter (Drake).",
    )
    parser.add_argument("--version", action="version", version=_version())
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
    sim.add_argument(
        "--duration", type=_positive_float("seconds"), default=2.0, help="simulated seconds"
    )
    sim.add_argument("--out", required=True, help="folder for the PNG images")
    sim.add_argument("--meshcat", action="store_true", help="serve Meshcat and print its URL")
    sim.set_defaults(run=_sim)

    build = commands.add_parser("build-graph", help="build a PPS Graph (reach paper §II.A-B)")
    build.add_argument("--scenario", default="reach", help="built-in name or YAML file")
    build.add_argument("--set", metavar="YAML", help="YAML scenario overrides")
    build.add_argument(
        "--kind",
        choices=["sampled", "learning"],
        default="sampled",
        help="sampled: nodes drawn with the collision checker (default); learning: the "
        "9-node, 40-edge Learning Graph from recorded poses",
    )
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
        choices=[
            "uniform",
            "hand-in-view",
            "hand-in-every-view",
            "hand-near-surface",
            "natural-near-surface",
        ],
        help="uniform within the joint limits; only where some camera (every camera) sees "
        "the gripper; past a third of the nodes, mostly where a depth camera sees the "
        "gripper near the surface beneath it; or babbled within --sigma of the Learning "
        "Graph's postures where a depth camera sees it so (default: the scenario's)",
    )
    build.add_argument(
        "--sigma",
        type=_positive_float("rad"),
        help="natural-near-surface's babbling step around each posture (default 0.35 rad)",
    )
    build.add_argument(
        "--arm-moments",
        action="store_true",
        help="also keep when the rest of the arm covered each pixel (--swept exact); the "
        "agent then tells moves that meet an object with the arm (feature arm_contact)",
    )
    build.add_argument(
        "--frame-step",
        type=_positive_float("rad"),
        help=f"rad between the rendered frames of a sampled graph's moves (--swept exact; "
        f"default {FRAME_STEP})",
    )
    build.add_argument(
        "--seed", type=_non_negative, default=0, help="seed of the sampled nodes (default 0)"
    )
    build.add_argument("--jobs", type=_count, help="worker processes (default: one per core)")
    build.add_argument("--out", required=True, help="graph file (.h5) to write")
    build.add_argument("--resume", action="store_true", help="finish an interrupted build")
    build.set_defaults(run=_build_graph)

    experiment = commands.add_parser(
        "experiment",
        help="run one of the papers' experiments",
        description="Run them in order, each with the same --agent file. Reach paper: "
        "babble (Experiments 2-3) -> reach (Experiment 4) -> reach-avoid (Experiments 5-6). "
        "Grasp paper: grasp-reach (practice until 6 grasps) -> grasp-openness (Experiment 1) "
        "-> grasp (Experiment 2); grasp-wrist (ours: learning the wrist, before grasp --method "
        "wrist) after grasp-openness. Rerunning the same command into the same --out resumes it "
        "where it stopped.",
    )
    experiment.add_argument(
        "name",
        metavar="NAME",
        choices=[
            "babble",
            "reach",
            "reach-avoid",
            "grasp-reach",
            "grasp-openness",
            "grasp-wrist",
            "grasp",
        ],
        help="the experiment: babble, reach, reach-avoid, grasp-reach, grasp-openness, "
        "grasp-wrist or grasp",
    )
    experiment.add_argument(
        "--scenario", help="built-in name or YAML file (default: grasp for grasp-*, else reach)"
    )
    experiment.add_argument(
        "--method",
        choices=[
            "baseline",
            "cosine",
            "cosine-jacobian",
            "closed-loop",
            "cosine-servo",
            "wrist",
            "all",
        ],
        default="all",
        help="grasp: the final-edge method(s) of Experiment 2",
    )
    experiment.add_argument(
        "--workers",
        type=_count,
        help="processes for independent trials (reach-avoid and the grasp experiments; "
        "default one per core, the same log for any count); babble and reach learn from "
        "trial to trial and run in order",
    )
    experiment.add_argument(
        "--without-synchronous",
        action="store_true",
        help="reach-avoid: plan without synchronous contact, in a graph with moments too "
        "(an ablation; P(Bump | B) is then summed over the sets that differ only in it)",
    )
    experiment.add_argument("--graph", required=True, help="graph file from build-graph")
    experiment.add_argument("--agent", required=True, help="agent file (JSON), read and extended")
    experiment.add_argument(
        "--trials",
        type=_count,
        help=f"trials (default the paper's: babble {TRIALS['babble']} edges, reach "
        f"{TRIALS['reach']}, reach-avoid {TRIALS['reach-avoid']} environments of two trials, "
        f"grasp-reach until {TRIALS['grasp-reach-grasps']} grasps (at most "
        f"{TRIALS['grasp-reach']}), grasp-wrist {TRIALS['grasp-wrist']} placements at "
        f"{len(WRIST_OFFSETS)} offsets each, "
        f"grasp {TRIALS['grasp']} placements per method; "
        "grasp-openness takes none: it repeats the practice's grasps)",
    )
    experiment.add_argument(
        "--seed",
        type=_non_negative,
        default=0,
        help="seed of the objects' placements and the agent's choices (default 0)",
    )
    experiment.add_argument("--out", required=True, help="folder for results.json, figures, log")
    experiment.add_argument(
        "--rerun", type=_non_negative, metavar="N", help="run trial N of the log in --out again"
    )
    experiment.set_defaults(run=_experiment)

    pool = commands.add_parser(
        "pool", help="pool several runs of one experiment (e.g. one per seed) into one sample"
    )
    pool.add_argument("results", nargs="+", help="results.json files of one experiment")
    pool.add_argument("--json", action="store_true", help="one JSON object")
    pool.add_argument(
        "--mixed-graphs",
        action="store_true",
        help="pool runs in graphs of different kinds (the Learning Graph and sampled ones), "
        "which are otherwise refused",
    )
    pool.set_defaults(run=_pool)

    again = commands.add_parser(
        "reproduce",
        help="build the graphs and run every experiment of both papers into a report",
        description="Builds each seed's graphs and runs every experiment of the chosen papers "
        "in order (reach: Learning Graph, sampled graphs, babble, reach, reach-avoid in both "
        "graphs; grasp: graph, grasp-reach, grasp-openness, grasp-wrist, grasp), each step a "
        "pps-drake command in its own process, recorded in OUT/steps.json when finished. Run "
        "it again with the same arguments to resume: finished steps are skipped, an "
        "interrupted one resumes. Writes OUT/report.md and OUT/report.html (figures embedded).",
    )
    again.add_argument(
        "--quick",
        action="store_true",
        help="smaller graphs and trial counts (stated at the top of the report)",
    )
    again.add_argument(
        "--paper", choices=["reach", "grasp", "both"], default="both", help="(default both)"
    )
    again.add_argument(
        "--seeds",
        type=_seed_list,
        default=[1],
        help="seeds, comma-separated: each seeds its graphs and its experiments (default 1)",
    )
    again.add_argument(
        "--workers",
        type=_count,
        help="processes for independent trials in each experiment (default one per core)",
    )
    again.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local: the chains one after another on this machine (default); ray: every "
        "chain (paper, seed) at once on the Ray cluster RAY_ADDRESS names, else on one Ray "
        "starts here (pip install -e '.[cluster]'; --out must be a folder every node sees)",
    )
    again.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="a workcell of your own (scenario YAML) for the one paper --paper names, in place "
        "of its built-in scenario",
    )
    again.add_argument("--out", required=True, help="folder of the run (created, or resumed)")
    again.set_defaults(run=_reproduce)

    see = commands.add_parser(
        "replay",
        help="run one logged trial again and save it as an HTML animation",
        description="Runs trial N of the experiment logged in DIR (babble, reach, "
        "reach-avoid, grasp-reach or grasp) again, as --rerun does, with the scene recorded "
        "in Meshcat, the agent's path (its nodes' fingertips) and the target marked, and "
        "saves the recording as one HTML file that a browser plays offline.",
    )
    see.add_argument("dir", help="the experiment's --out folder (holds trials.jsonl)")
    see.add_argument("--trial", type=_non_negative, required=True, metavar="N")
    see.add_argument("--graph", required=True, help="the graph file the experiment used")
    see.add_argument("--scenario", help="the experiment's scenario (default: the graph's)")
    see.add_argument("--agent", help="the agent file a grasp log ran with (grasp only)")
    see.add_argument("--html", required=True, metavar="FILE", help="the recording to write")
    see.set_defaults(run=_replay)

    info = commands.add_parser("graph-info", help="describe a graph file")
    info.add_argument("file", help="graph file (.h5) from build-graph")
    info.add_argument("--json", action="store_true", help="one JSON object")
    info.add_argument("--plot", metavar="PNG", help="draw the nodes like the reach paper's Fig. 2")
    info.set_defaults(run=_graph_info)
    return parser


# The errors whose message says it all (what is wrong, where, what to do): printed as one
# line, exit code 2. Each is looked up only if its module was loaded, since only then can
# it have been raised; importing them all would cost every command a second.
KNOWN_ERRORS = {
    "pps_drake.scenario": "ScenarioError",
    "pps_drake.graph.build": "BuildError",
    "pps_drake.graph.store": "GraphFileError",
    "pps_drake.agent.knowledge": "AgentFileError",
    "pps_drake.experiments.results": "ExperimentError",
}


def _known_errors() -> tuple[type[Exception], ...]:
    loaded = [getattr(sys.modules[m], name) for m, name in KNOWN_ERRORS.items() if m in sys.modules]
    return (UsageError, *loaded)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except Exception as e:
        if not isinstance(e, _known_errors()):
            raise
        print(f"pps-drake: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        again = {
            "experiment": "; finished work is kept (rerun the same command to resume)",
            "build-graph": "; finished work is kept (add --resume to finish it)",
        }.get(args.command, "")
        print(f"pps-drake: interrupted{again}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

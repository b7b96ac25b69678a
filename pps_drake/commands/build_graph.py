"""``pps-drake build-graph``: a PPS Graph (reach paper §II.A-B; grasp paper §II.A, §V.C)."""

from __future__ import annotations

import logging
from pathlib import Path

from pps_drake.commands.args import (
    WORKERS_HELP,
    UsageError,
    add_command,
    count,
    non_negative,
    output_file,
    positive_float,
    worker_processes,
)

log = logging.getLogger(__name__)

# Named in --help, kept here rather than imported (importing it would load the renderer on
# every command); tests/test_cli_errors.py checks it against graph.percepts.FRAME_STEP.
FRAME_STEP = 0.1
SAMPLINGS = (
    "uniform",
    "hand-in-view",
    "hand-in-every-view",
    "hand-near-surface",
    "natural-near-surface",
)


def add(commands) -> None:
    build = add_command(commands, "build-graph", help="build a PPS Graph (reach paper §II.A-B)")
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
    # uniform, exact swept regions; grasp 3000 nodes by radius, natural-near-surface, none).
    build.add_argument(
        "--nodes", type=count, help="nodes of a sampled graph (default: the scenario's)"
    )
    build.add_argument(
        "--k", type=int, help="join each node to its k nearest neighbours (default: the scenario's)"
    )
    build.add_argument(
        "--radius",
        type=float,
        help="join nodes closer than this (rad) instead of k-NN (default: the scenario's)",
    )
    build.add_argument(
        "--swept",
        choices=["exact", "hull", "none"],
        help="the gripper's swept regions: rendered frames, the endpoints' hull, or none "
        "(default: the scenario's)",
    )
    build.add_argument(
        "--sampling",
        choices=SAMPLINGS,
        help="uniform within the joint limits; only where some camera (every camera) sees "
        "the gripper; past a third of the nodes, mostly where a depth camera sees the "
        "gripper near the surface beneath it; or babbled within --sigma of the Learning "
        "Graph's postures where a depth camera sees it so (default: the scenario's)",
    )
    build.add_argument(
        "--sigma",
        type=positive_float("rad"),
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
        type=positive_float("rad"),
        help=f"rad between the rendered frames of a sampled graph's moves (--swept exact; "
        f"default {FRAME_STEP})",
    )
    build.add_argument(
        "--seed", type=non_negative, default=0, help="seed of the sampled nodes (default 0)"
    )
    build.add_argument("--workers", type=count, help=WORKERS_HELP)
    build.add_argument("--out", required=True, help="graph file (.h5) to write")
    build.add_argument("--resume", action="store_true", help="finish an interrupted build")
    build.set_defaults(run=run)


def run(args) -> int:
    from pps_drake.graph.build import BuildError, build_graph, for_scenario
    from pps_drake.workcell.scenario import LoadScenario

    output_file(args.out, "--out", links=True)  # built where a link points (graph.build)
    if args.k is not None and args.radius is not None and args.radius > 0:
        raise UsageError(
            f"--k {args.k} and --radius {args.radius:g}: a graph joins its nodes one way, its "
            "k nearest neighbours or those within the radius; give one of them"
        )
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
    report = build_graph(
        scenario, settings, args.out, resume=args.resume, jobs=worker_processes(args.workers)
    )
    if report.edges == 0:  # no experiment can move along it (graph.store.load_graph)
        Path(report.path).unlink()
        raise BuildError(
            f"--out {args.out}: the {report.nodes} nodes built have no edge between them, so "
            "no experiment could move along the graph; it was not kept: build again with a "
            "larger --radius (or --k) or more --nodes"
        )
    log.info("wrote %s: %d nodes, %d directed edges", report.path, report.nodes, report.edges)
    if report.dropped_edges:
        log.info("dropped %d directed edges the collision checker rejected", report.dropped_edges)
    log.info("digest %s", report.digest)
    log.debug("%-26s %9s %9s", "stage", "seconds", "items/s")
    for stage, seconds in report.seconds.items():
        rate = report.items_per_second.get(stage)
        log.debug("%-26s %9.2f %9s", stage, seconds, f"{rate:.1f}" if rate else "")
    return 0

"""``pps-drake reproduce``: both papers' chains, step by step, resumable, into a report."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from pps_drake.commands.args import UsageError, add_command, count, output_folder, seed_list

log = logging.getLogger(__name__)


def add(commands) -> None:
    again = add_command(
        commands,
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
        type=seed_list,
        default=[1],
        help="seeds, comma-separated: each seeds its graphs and its experiments (default 1)",
    )
    again.add_argument(
        "--workers",
        type=count,
        help="processes for independent trials in each experiment (default one per core)",
    )
    again.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local: the chains one after another on this machine (default); ray: every "
        "chain (paper, seed) at once on the Ray cluster RAY_ADDRESS names, else on one Ray "
        "starts here (Ray comes with the cluster extra: pip install 'pps_drake[cluster]'; "
        "--out must be a folder every node sees)",
    )
    again.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="a workcell of your own (scenario YAML) for the one paper --paper names, in place "
        "of its built-in scenario",
    )
    again.add_argument("--out", required=True, help="folder of the run (created, or resumed)")
    again.set_defaults(run=run)


def run(args) -> int:
    from pps_drake.reproduce import (
        FULL,
        PAPERS,
        QUICK,
        ReproduceError,
        reproduce,
        unlearned_thresholds,
    )

    out = output_folder(args.out)
    papers = PAPERS if args.paper == "both" else (args.paper,)
    scale = QUICK if args.quick else FULL
    try:
        report = reproduce(
            out,
            papers,
            args.seeds,
            scale,
            args.workers,
            say=log.info,
            engine=args.engine,
            scenario=args.scenario,
        )
    except ReproduceError as e:  # a folder of another run's settings, no Ray
        raise UsageError(str(e)) from None
    print(f"report: {report} and {report.with_suffix('.html')}")
    steps = json.loads((out / "steps.json").read_text())["steps"]
    failed = [key for key, entry in steps.items() if entry["outcome"] != "done"]
    if failed:
        unlearned = unlearned_thresholds(out, steps)
        if unlearned:
            log.error(
                "%s learned no change threshold (no babble move moved the object), so the "
                "reach steps after it fail, and a rerun would fail the same way: run another "
                "seed (--seeds) or the papers' scale (without --quick) into another --out",
                ", ".join(unlearned),
            )
        log.error("%d step(s) failed: %s; rerun to retry them", len(failed), ", ".join(failed))
        return 1
    return 0

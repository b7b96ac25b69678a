"""``pps-drake experiment NAME``: one of the papers' experiments, resumable from its log."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

from pps_drake.agent.methods import CHOICES
from pps_drake.commands.args import add_command, count, non_negative, output_folder

log = logging.getLogger(__name__)

NAMES = (
    "babble",
    "reach",
    "reach-avoid",
    "grasp-reach",
    "grasp-openness",
    "grasp-wrist",
    "grasp",
)
# Defaults named in --help, kept here rather than imported (importing them would load the
# renderer on every command); tests/test_cli_errors.py checks them against their sources.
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


def add(commands) -> None:
    experiment = add_command(
        commands,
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
        choices=NAMES,
        help="the experiment: babble, reach, reach-avoid, grasp-reach, grasp-openness, "
        "grasp-wrist or grasp",
    )
    experiment.add_argument(
        "--scenario", help="built-in name or YAML file (default: grasp for grasp-*, else reach)"
    )
    experiment.add_argument(
        "--method",
        choices=CHOICES,
        default="all",
        help="grasp: the final-edge method(s) of Experiment 2",
    )
    experiment.add_argument(
        "--workers",
        type=count,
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
        type=count,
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
        type=non_negative,
        default=0,
        help="seed of the objects' placements and the agent's choices (default 0)",
    )
    experiment.add_argument("--out", required=True, help="folder for results.json, figures, log")
    experiment.add_argument(
        "--rerun", type=non_negative, metavar="N", help="run trial N of the log in --out again"
    )
    experiment.set_defaults(run=run)


def run(args) -> int:
    output_folder(args.out)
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
    for line in summary:
        print(line)
    log.info("%.1f min wall time", (time.perf_counter() - start) / 60)
    return 0

"""``pps-drake experiment NAME``: one of the papers' experiments, resumable from its log."""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

from pps_drake.agent.methods import CHOICES
from pps_drake.commands.args import (
    UsageError,
    add_command,
    count,
    named_path,
    non_negative,
    output_folder,
    worker_processes,
)

log = logging.getLogger(__name__)

NAMES = (
    "babble",
    "reach",
    "reach-avoid",
    "grasp-reach",
    "grasp-openness",
    "grasp-wrist",
    "grasp",
    "grasp-place",
)
# Defaults named in --help, kept here rather than imported (importing them would load the
# renderer on every command); tests/test_cli_errors.py checks them against their sources.
WRIST_OFFSETS = tuple(range(0, 180, 15))  # experiments.grasp_repeats.WRIST_OFFSETS
TRIALS = {  # experiments.run.DEFAULT_TRIALS and experiments.grasp's counts
    "babble": 72,
    "reach": 100,
    "reach-avoid": 25,
    "grasp-reach": 300,
    "grasp-reach-grasps": 6,
    "grasp": 40,
    "grasp-wrist": 10,
    "grasp-place": 40,
}


# Each experiment's line in ``experiment --help``, the opening of its own ``--help``, what
# its --trials counts, and the options of its own (hidden from the others' --help; given to
# another experiment, they are refused with a word on where they apply).
ABOUT = {
    "babble": (
        "Experiments 2-3 of the reach paper (§II.D-E, Figs. 5-6): random edges forward-back-"
        "forward with one object; learns each camera's change threshold and P(Bump | B). "
        "Starts the agent file.",
        f"edges to babble (default the paper's {TRIALS['babble']})",
    ),
    "reach": (
        "Experiment 4 of the reach paper (§II.F-G, Figs. 6, 8): reaches for one object, "
        "learning which final edges reach it fully (Naive Bayes over D). Needs babble's agent.",
        f"reaches (default the paper's {TRIALS['reach']})",
    ),
    "reach-avoid": (
        "Experiments 5-6 of the reach paper (§II.H-I, Fig. 9): reach one object and avoid "
        "another, in the Learning Graph (Experiment 5) or a sampled graph (Experiment 6). "
        "Needs reach's agent.",
        f"environments of two trials each (default the paper's {TRIALS['reach-avoid']})",
    ),
    "grasp-reach": (
        "The grasp paper's practice (§IV): reaches with the gripper fully open until "
        f"{TRIALS['grasp-reach-grasps']} perceived grasps; learns the grasp's image change. "
        "Starts the agent file.",
        f"trials, exactly (default: until {TRIALS['grasp-reach-grasps']} grasps, at most "
        f"{TRIALS['grasp-reach']})",
    ),
    "grasp-openness": (
        "Experiment 1 of the grasp paper (Fig. 3): each practice grasp repeated at every "
        "gripper opening; adopts the opening to grasp with. Needs grasp-reach's agent.",
        None,
    ),
    "grasp-wrist": (
        "Ours: the wrist practice (the grasp paper's §V.A third condition), grasps at "
        f"{len(WRIST_OFFSETS)} wrist offsets per placement; learns the offset for --method "
        "wrist. Needs grasp-openness's agent.",
        f"placements, at {len(WRIST_OFFSETS)} offsets each (default {TRIALS['grasp-wrist']})",
    ),
    "grasp": (
        "Experiment 2 of the grasp paper (Figs. 4-5): each grasp method's reaches and grasps "
        "at the same placements. Needs grasp-openness's agent (grasp-wrist's for wrist).",
        f"placements per method (default the paper's {TRIALS['grasp']})",
    ),
    "grasp-place": (
        "Experiment 3 (ours, beyond the grasp paper): grasps the block (closed-loop), carries "
        "it along the graph to a flat mark it sees, lowers it and lets go. Needs "
        "grasp-openness's agent.",
        f"trials (default {TRIALS['grasp-place']})",
    ),
}
PARALLEL = ("reach-avoid", "grasp-reach", "grasp-openness", "grasp-wrist", "grasp", "grasp-place")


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
        "where it stopped. `pps-drake experiment NAME --help` tells one experiment's options.",
    )
    names = experiment.add_subparsers(
        dest="name", metavar="NAME", required=True, title="the experiments (NAME)"
    )
    for name in NAMES:
        about, trials = ABOUT[name]
        _options(add_command(names, name, help=about, description=about), name, trials)


def _options(parser, name: str, trials: str | None) -> None:
    """One experiment's options; those of other experiments are accepted but hidden."""

    def own(*names: str) -> bool:
        return name in names

    scenario = "grasp" if name.startswith("grasp") else "reach"
    parser.add_argument("--graph", required=True, help="graph file from build-graph")
    parser.add_argument("--agent", required=True, help="agent file (JSON), read and extended")
    parser.add_argument("--out", required=True, help="folder for results.json, figures, log")
    parser.add_argument(
        "--seed",
        type=non_negative,
        default=None,
        help="seed of the objects' placements and the agent's choices (default 0); with "
        "--rerun, the log's own",
    )
    parser.add_argument(
        "--scenario", default=None, help=f"built-in name or YAML file (default {scenario})"
    )
    parser.add_argument("--trials", type=count, help=trials if trials else argparse.SUPPRESS)
    parser.add_argument(
        "--workers",
        type=count,
        help="processes for independent trials (default one per core; the same log for any count)"
        if own(*PARALLEL)
        else "babble and reach learn from trial to trial and run in order: 1",
    )
    parser.add_argument(
        "--method",
        choices=CHOICES,
        default="all",
        help="the final-edge method(s) of Experiment 2" if own("grasp") else argparse.SUPPRESS,
    )
    parser.add_argument(
        "--without-synchronous",
        action="store_true",
        help="plan without synchronous contact, in a graph with moments too (an ablation; "
        "P(Bump | B) is then summed over the sets that differ only in it)"
        if own("reach-avoid")
        else argparse.SUPPRESS,
    )
    parser.add_argument(
        "--rerun", type=non_negative, metavar="N", help="run trial N of the log in --out again"
    )
    parser.set_defaults(run=run)


def run(args) -> int:
    output_folder(args.out)
    named_path(args.agent, "--agent", "agent file (JSON) to read and extend")
    if Path(args.agent).resolve() == Path(args.out).resolve():
        raise UsageError(
            f"--agent {args.agent} and --out {args.out} name the same path: the agent file "
            "is a JSON file beside the run's folder (or anywhere else), not the folder itself"
        )
    start = time.perf_counter()
    from pps_drake.experiments.run import GRASP_EXPERIMENTS, run_experiment

    grasp = args.name in GRASP_EXPERIMENTS
    scenario = args.scenario or ("grasp" if grasp else "reach")
    parallel = grasp or args.name == "reach-avoid"  # independent trials
    workers = worker_processes(args.workers) or (os.cpu_count() or 1 if parallel else 1)
    summary = run_experiment(
        args.name,
        scenario,
        args.graph,
        args.agent,
        args.trials,
        0 if args.seed is None and args.rerun is None else args.seed,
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

"""``pps-drake replay``: one logged trial run again, recorded in Meshcat as one HTML file."""

from __future__ import annotations

from pathlib import Path

from pps_drake.commands.args import add_command, non_negative, output_file


def add(commands) -> None:
    see = add_command(
        commands,
        "replay",
        help="run one logged trial again and save it as an HTML animation",
        description="Runs trial N of the experiment logged in DIR (babble, reach, "
        "reach-avoid, grasp-reach or grasp) again, as --rerun does, with the scene recorded "
        "in Meshcat, the agent's path (its nodes' fingertips) and the target marked, and "
        "saves the recording as one HTML file that a browser plays offline; the re-run's "
        "record (and whether it agrees with the logged one) goes beside it, FILE with .json "
        "for .html. DIR is only read.",
    )
    see.add_argument("dir", help="the experiment's --out folder (holds trials.jsonl)")
    see.add_argument(
        "--trial",
        type=non_negative,
        required=True,
        metavar="N",
        help="the trial to run again: its number in DIR/trials.jsonl, from 0",
    )
    see.add_argument("--graph", required=True, help="the graph file the experiment used")
    see.add_argument("--scenario", help="the experiment's scenario (default: the graph's)")
    see.add_argument("--agent", help="the agent file a grasp log ran with (grasp only)")
    see.add_argument("--html", required=True, metavar="FILE", help="the recording to write")
    see.set_defaults(run=run)


def run(args) -> int:
    from pps_drake.agent.knowledge import load_knowledge
    from pps_drake.experiments.replay import replay
    from pps_drake.graph.store import load_graph
    from pps_drake.workcell.scenario import LoadScenario

    html = output_file(args.html, "--html", ".html")
    scenario = LoadScenario(args.scenario) if args.scenario else None
    knowledge = load_knowledge(args.agent) if args.agent else None
    graph = load_graph(args.graph)
    path, agree = replay(graph, Path(args.dir), args.trial, html, scenario, knowledge)
    verdict = "agrees with" if agree else "differs from"
    print(f"recording: {html} (open it in a browser, no server needed)")
    print(f"trial {args.trial} re-run, its record in {path}; it {verdict} the logged trial")
    return 0

"""``pps-drake pool``: several runs of one experiment (one per seed, say) as one sample,
with 95% Wilson intervals beside the paper's numbers."""

from __future__ import annotations

import json
from pathlib import Path

from pps_drake.commands.args import UsageError, add_command


def add(commands) -> None:
    pool = add_command(
        commands,
        "pool",
        help="pool several runs of one experiment (e.g. one per seed) into one sample",
    )
    pool.add_argument("results", nargs="+", help="results.json files of one experiment")
    pool.add_argument("--json", action="store_true", help="one JSON object")
    pool.add_argument(
        "--mixed-graphs",
        action="store_true",
        help="pool runs in graphs of different kinds (the Learning Graph and sampled ones), "
        "which are otherwise refused",
    )
    pool.set_defaults(run=run)


def run(args) -> int:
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

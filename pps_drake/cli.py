"""The ``pps-drake`` command."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ScenarioError as e:
        print(f"pps-drake: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""``pps-drake sim``: the workcell through a scripted arm motion, its cameras' images."""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

from pps_drake.commands.args import add_command, output_folder, positive_float

log = logging.getLogger(__name__)


def add(commands) -> None:
    sim = add_command(
        commands,
        "sim",
        help="simulate the workcell through a scripted arm motion and save camera images",
    )
    sim.add_argument(
        "--scenario", default="reach", help="built-in name (reach, grasp) or YAML file"
    )
    sim.add_argument(
        "--set", metavar="YAML", help="YAML overrides, e.g. 'objects: {green_cube: {}}'"
    )
    sim.add_argument(
        "--duration", type=positive_float("seconds"), default=2.0, help="simulated seconds"
    )
    sim.add_argument("--out", required=True, help="folder for the PNG images")
    sim.add_argument("--meshcat", action="store_true", help="serve Meshcat and print its URL")
    sim.set_defaults(run=run)


def run(args) -> int:
    from pps_drake.workcell.scenario import LoadScenario
    from pps_drake.workcell.sim import RunScriptedSimulation

    output_folder(args.out)
    scenario = LoadScenario(args.scenario, overrides=args.set)
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        log.warning("Meshcat: %s", meshcat.web_url())  # said even with -q: it is the point
    start = time.perf_counter()
    written = RunScriptedSimulation(scenario, args.duration, Path(args.out), meshcat)
    elapsed = time.perf_counter() - start
    for path in written:
        print(path)
    log.info("simulated %g s in %.1f s wall time", args.duration, elapsed)
    if meshcat is not None and sys.stdin.isatty():
        input("Meshcat stays up until you press Enter. ")
    return 0

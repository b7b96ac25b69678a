"""Workcell speed: diagram build, simulation real-time factor and camera render rates.

Run by hand: ``python benchmarks/bench_workcell.py``. Prints one table; asserts nothing.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.analysis import Simulator

from pps_drake.workcell.scenario import LoadScenario
from pps_drake.workcell.sim import MakeScriptedSimulation
from pps_drake.workcell.workcell import FixDefaultCommands, MakeWorkcell


def _rate(count: int, seconds: float) -> str:
    return f"{count / seconds:8.1f}"


def bench_build(name: str, repeats: int = 5) -> tuple[str, str, str]:
    scenario = LoadScenario(name)
    start = time.perf_counter()
    for _ in range(repeats):
        MakeWorkcell(scenario)
    seconds = (time.perf_counter() - start) / repeats
    return (f"build workcell ({name})", f"{seconds * 1000:8.1f}", "ms per build")


def bench_simulation(name: str, duration: float = 4.0) -> tuple[str, str, str]:
    scenario = LoadScenario(name)
    diagram, _ = MakeScriptedSimulation(scenario, duration)
    simulator = Simulator(diagram)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    seconds = time.perf_counter() - start
    return (f"scripted motion ({name})", f"{duration / seconds:8.2f}", "x real time")


def bench_render(name: str, port_suffix: str, frames: int = 100) -> tuple[str, str, str]:
    scenario = LoadScenario(name)
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    ports = [
        workcell.GetOutputPort(f"{camera}.{port_suffix}")
        for camera in scenario.cameras
        if workcell.HasOutputPort(f"{camera}.{port_suffix}")
    ]
    plant = workcell.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = plant.GetPositions(plant_context)
    for port in ports:  # the first render of each camera pays for renderer set-up
        port.Eval(context)
    start = time.perf_counter()
    for i in range(frames):
        # A new arm configuration each frame, so that nothing is served from the cache.
        q_i = q.copy()
        q_i[:7] += 0.01 * np.sin(i)
        plant.SetPositions(plant_context, q_i)
        for port in ports:
            port.Eval(context)
    seconds = time.perf_counter() - start
    return (
        f"render {port_suffix} ({name}, per camera)",
        _rate(frames * len(ports), seconds),
        "frames/s",
    )


def main() -> None:
    rows = [
        bench_build("reach"),
        bench_build("grasp"),
        bench_simulation("reach"),
        bench_simulation("grasp"),
        bench_render("reach", "rgb_image"),
        bench_render("reach", "label_image"),
        bench_render("grasp", "rgb_image"),
        bench_render("grasp", "depth_image"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measurement':<{width}}  {'value':>8}  unit")
    for label, value, unit in rows:
        print(f"{label:<{width}}  {value}  {unit}")


if __name__ == "__main__":
    main()

"""Agreement of the colour-marker gripper segment G(I) with the renderer's label image.

For random arm configurations around the initial one (seed 0), each camera's G(I) from
``gripper_segment`` is compared with the pixels the label image gives to the gripper's
bodies. Prints IOU percentiles per camera; frames where neither shows the gripper are left
out. Run by hand: ``python benchmarks/bench_gripper_segmentation.py [--samples N]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from pps_drake.perception.masks import gripper_segment, iou
from pps_drake.scenario import LoadScenario
from pps_drake.workcell import GRIPPER_BODIES, ROBOT, FixDefaultCommands, GetPlant, MakeWorkcell


def measure(name: str, samples: int, seed: int = 0) -> dict[str, list[float]]:
    scenario = LoadScenario(name)
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    plant = GetPlant(workcell)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    robot = plant.GetModelInstanceByName(ROBOT)
    labels = [int(plant.GetBodyByName(b, robot).index()) for b in GRIPPER_BODIES]
    rng = np.random.default_rng(seed)
    q0 = plant.GetPositions(plant_context, robot)
    result: dict[str, list[float]] = {camera: [] for camera in scenario.cameras}
    for _ in range(samples):
        q = q0.copy()
        q[:7] += rng.uniform(-0.4, 0.4, 7)
        plant.SetPositions(plant_context, robot, q)
        for camera in scenario.cameras:
            rgb = workcell.GetOutputPort(f"{camera}.rgb_image").Eval(context).data
            label = workcell.GetOutputPort(f"{camera}.label_image").Eval(context).data[..., 0]
            value = iou(gripper_segment(rgb), np.isin(label, labels))
            if value is not None:
                result[camera].append(value)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=50)
    args = parser.parse_args()
    columns = ("frames", "min", "p10", "median", "mean")
    print(f"{'scenario':<8} {'camera':<8} " + " ".join(f"{c:>6}" for c in columns))
    for name in ("reach", "grasp"):
        for camera, values in measure(name, args.samples).items():
            v = np.array(values)
            p0, p10, p50 = np.percentile(v, [0, 10, 50])
            print(
                f"{name:<8} {camera:<8} {len(v):>6} {p0:6.3f} {p10:6.3f} {p50:6.3f} {v.mean():6.3f}"
            )


if __name__ == "__main__":
    main()

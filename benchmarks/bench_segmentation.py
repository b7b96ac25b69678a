"""Agreement of the agent's segments with the renderer's label image (ground truth).

G(I), the gripper segment, is found by its marker colour (``gripper_segment``); R(I), the
robot segment, by change against the median background of all the frames of one camera
(``robot_segments``), as a graph build does over its nodes. For the nodes of a sampled graph
(collision-free configurations, seed 0, noise on), each is compared with the pixels the
label image gives to the gripper's bodies, or to the bodies that move with the left arm.
Prints IOU percentiles per camera; frames where neither segment nor label shows the part are
left out.

Run by hand: ``python benchmarks/bench_segmentation.py [--samples N]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from pps_drake.graph.sampling import sample_nodes
from pps_drake.perception.masks import gripper_segment, iou, robot_segments
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import LoadScenario
from pps_drake.workcell.workcell import (
    GRIPPER_BODIES,
    ROBOT,
    FixDefaultCommands,
    GetPlant,
    MakeWorkcell,
)


def measure(name: str, samples: int, seed: int = 0) -> dict[tuple[str, str], list[float]]:
    scenario = LoadScenario(name)
    scenario.objects = {}
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    plant = GetPlant(workcell)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    robot = plant.GetModelInstanceByName(ROBOT)
    gripper_labels = [int(plant.GetBodyByName(b, robot).index()) for b in GRIPPER_BODIES]
    arm_labels = [int(i) for i in plant.GetBodyIndices(robot)]
    nodes = sample_nodes(FeasibilityChecker(scenario), samples, np.random.default_rng(seed))
    q = plant.GetPositions(plant_context, robot)
    frames = {camera: [] for camera in scenario.cameras}
    for k, node in enumerate(nodes):
        q[:7] = node
        plant.SetPositions(plant_context, robot, q)
        context.SetTime(1.0 + k)
        for camera in scenario.cameras:
            rgb = np.array(
                workcell.GetOutputPort(f"{camera}.rgb_image").Eval(context).data[..., :3]
            )
            label = workcell.GetOutputPort(f"{camera}.label_image").Eval(context).data[..., 0]
            frames[camera].append((rgb, np.array(label)))
    result = {}
    for camera, items in frames.items():
        images = np.stack([rgb for rgb, _ in items])
        robot_masks = robot_segments(images)
        g, r = [], []
        for (rgb, label), robot_mask in zip(items, robot_masks, strict=True):
            gripper = gripper_segment(rgb)
            for values, found, truth in (
                (g, gripper, np.isin(label, gripper_labels)),
                # The torso and right arm never move: they are background to the agent.
                (
                    r,
                    robot_mask | gripper,
                    np.isin(label, arm_labels) & ~_static(label, plant, robot),
                ),
            ):
                value = iou(found, truth)
                if value is not None:
                    values.append(value)
        result[(camera, "G(I)")] = g
        result[(camera, "R(I)")] = r
    return result


def _static(label: np.ndarray, plant, robot) -> np.ndarray:
    """Pixels of robot bodies that do not move with the left arm's joints."""
    moving = set()
    for joint in ("left_s0",):
        moving |= {
            int(b)
            for b in plant.GetBodiesKinematicallyAffectedBy(
                [plant.GetJointByName(joint, robot).index()]
            )
        }
    static = [int(i) for i in plant.GetBodyIndices(robot) if int(i) not in moving]
    return np.isin(label, static)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    args = parser.parse_args()
    columns = ("frames", "min", "p10", "median", "mean")
    print(f"{'scenario':<8} {'camera':<8} {'segment':<7} " + " ".join(f"{c:>6}" for c in columns))
    for name in ("reach", "grasp"):
        for (camera, segment), values in measure(name, args.samples).items():
            v = np.array(values)
            p0, p10, p50 = np.percentile(v, [0, 10, 50])
            print(
                f"{name:<8} {camera:<8} {segment:<7} {len(v):>6} "
                f"{p0:6.3f} {p10:6.3f} {p50:6.3f} {v.mean():6.3f}"
            )


if __name__ == "__main__":
    main()

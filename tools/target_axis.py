"""How well the target's main axis can be read at the grasp scenario's first look.

Renders the grasp scenario's red block alone on the table at seeded placements, segments it
as the agent does at its first look (the change against the empty table), and compares two
readings of its main axis with the block's long side put through the camera's own model
(the experimenter's truth): the spread of the visible points (``planning.wrist.target_axis``,
what the ``wrist`` method uses) and the sides of the smallest rectangle round them
(``cv2.minAreaRect``). Both are read in the plane across straight down (from the camera's
pose) and across the table's normal as the agent could fit it from depth alone (1/d a plane
through a pinhole, over a ring round the target). An analysis for people: it reads ground
truth.

    python tools/target_axis.py [--placements 30] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses

import cv2
import numpy as np

from pps_drake.agent.perception import segment
from pps_drake.perception.masks import surface_fit, valid_depth, without_depth_edges
from pps_drake.planning.grasp import scaled
from pps_drake.planning.wrist import cross_angle, cross_basis, surface_normal, target_axis
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement
from pps_drake.workcell.workcell import MakeWorkcell

BLOCK = "red_block"
HALF_LONG_SIDE = 0.0375  # m: the block's 7.5 cm side runs along its own y axis
HEIGHT = 0.06
K = 100.0  # pixels per metre of depth, as the agent's graphs give it (depth_scale)


def render(scenario, placement: ObjectPlacement | None):
    objects = {BLOCK: placement or ObjectPlacement(x=3.0, y=3.0)}
    workcell = MakeWorkcell(dataclasses.replace(scenario, objects=objects))
    context = workcell.CreateDefaultContext()
    rgb = workcell.GetOutputPort("camera0.rgb_image").Eval(context).data[..., :3].copy()
    depth = workcell.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0].copy()
    return rgb, depth


def rectangle_axis(points: np.ndarray, normal: np.ndarray) -> float:
    """The angle in [0, π) of the long side of the smallest rectangle round ``points``
    (scaled (u, v, d)) in the plane across ``normal``."""
    e1, e2 = cross_basis(normal)
    flat = np.column_stack([points @ e1, points @ e2]).astype(np.float32)
    _, (width, height), degrees = cv2.minAreaRect(flat)
    return float((np.radians(degrees) + (0.0 if width >= height else np.pi / 2)) % np.pi)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--placements", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scenario = LoadScenario("grasp")
    camera = scenario.cameras["camera0"]
    color, _ = camera.MakeCameras()
    X_CW = (
        camera.X_PB.GetDeterministicValue() @ color.core().sensor_pose_in_camera_body()
    ).inverse()
    intrinsics = color.core().intrinsics()

    def seen(p):  # the camera's model: a world point's (u, v, d), d scaled
        c = X_CW @ np.asarray(p)
        u = intrinsics.center_x() + intrinsics.focal_x() * c[0] / c[2]
        v = intrinsics.center_y() + intrinsics.focal_y() * c[1] / c[2]
        return scaled(np.array([u, v, c[2]]), K)

    empty, _ = render(scenario, None)
    rng = np.random.default_rng(args.seed)
    errors = []
    for _ in range(args.placements):
        x, y, yaw = rng.uniform(0.55, 0.8), rng.uniform(0.1, 0.45), rng.uniform(0, np.pi)
        rgb, depth = render(scenario, ObjectPlacement(x=x, y=y, yaw=yaw))
        found = segment(rgb, empty, 1)
        if not found:
            continue
        depth = without_depth_edges(depth)
        mask = found[0] & valid_depth(depth)
        vs, us = np.nonzero(mask)
        points = scaled(np.column_stack([us, vs, depth[vs, us]]), K)
        top = np.array([x, y, scenario.table_top_height + HEIGHT])
        side = np.array([-np.sin(yaw), np.cos(yaw), 0.0]) * HALF_LONG_SIDE
        long_side = seen(top + side) - seen(top - side)
        down = seen(top - [0, 0, 0.1]) - seen(top)
        surface = surface_fit(found[0], depth)  # the agent's fit of the table round it
        normal = surface_normal(surface, (us.mean(), vs.mean()), K)
        row = []
        for plane in (down, normal):
            truth = cross_angle(long_side, plane)
            for axis in (target_axis(points, plane)[0], rectangle_axis(points, plane)):
                row.append(abs(np.degrees((axis - truth + np.pi / 2) % np.pi - np.pi / 2)))
        errors.append(row)
    errors = np.array(errors)
    names = ("spread, across down", "rectangle, across down")
    names += ("spread, across the fitted normal", "rectangle, across the fitted normal")
    print(f"{len(errors)} placements; the axis's error against the block's long side (deg)")
    for name, column in zip(names, errors.T, strict=True):
        print(f"  {name:38s} median {np.median(column):5.1f}  beyond 30°: {(column > 30).sum()}")


if __name__ == "__main__":
    main()

"""Ground truth for the experimenter: object poses read from the plant.

These judge trials the way an experimenter watching the robot would (reach paper Fig. 8:
"experimenter ground truth observation"). Nothing here is ever an input of the agent.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, Diagram

from pps_drake.workcell.workcell import GetPlant


def ObjectPoses(workcell: Diagram, root_context: Context, names) -> dict[str, RigidTransform]:
    """World poses X_WO of the named objects' bodies."""
    plant = GetPlant(workcell)
    context = plant.GetMyContextFromRoot(root_context)
    poses = {}
    for name in names:
        instance = plant.GetModelInstanceByName(name)
        (body_index,) = plant.GetBodyIndices(instance)
        poses[name] = plant.EvalBodyPoseInWorld(context, plant.get_body(body_index))
    return poses


def PoseChange(X_before: RigidTransform, X_after: RigidTransform) -> tuple[float, float]:
    """(translation in m, rotation angle in rad) between two poses of one object."""
    distance = float(np.linalg.norm(X_after.translation() - X_before.translation()))
    R = X_before.rotation().inverse() @ X_after.rotation()
    angle = float(R.ToAngleAxis().angle())
    return distance, angle

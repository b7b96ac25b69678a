"""Objects at rest sleep: the simulation's economy, as game physics engines deactivate
resting bodies (Bullet's "sleeping", PhysX's "sleep").

An object standing still on the table, far from the arm, costs the contact solver as much
as one being pushed: its hydroelastic contact with the table is solved at every plant step
(about two thirds of a reach trial's plant time with two objects on the table,
docs/speed.md). Here such an object is locked (``RigidBody.Lock``): its velocity is held
at zero and SAP leaves its contact out. It wakes (is unlocked, at rest where it slept)
when anything that moves, the robot or an awake object, comes within ``WAKE_DISTANCE`` of
it, which at the arm's speeds is several checks before it could touch it.

This is the simulator's business alone, like its time step: no agent or experimenter
input changes, and a sleeping object is where it would be had it stayed free, but for the
creep of SAP's regularised friction (micrometres). Checks run every ``CHECK_PERIOD`` of
simulated time, between ``Simulator.AdvanceTo`` calls (``experiments.world.TrialWorld``),
at the same times in every run, so that the same seed gives the same trial.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import GeometryId, QueryObject, Role, SceneGraphInspector
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Context

CHECK_PERIOD = 0.02  # s of simulated time between checks
WAKE_DISTANCE = 0.10  # m: the arm's hand moves well under 1 m/s, 2 cm a check
REST_SPEED = 1e-3  # m/s of the body origin, and rad/s
REST_CHECKS = 5  # checks in a row at rest before an object sleeps (0.1 s)

ROBOT = "robot"


class SleepingObjects:
    """Puts ``names``' bodies (one each, free) to sleep and wakes them (module docstring).

    ``update`` takes the plant's context and the plant's SceneGraph query object; ``reset``
    starts a trial's counts afresh (locks live in the context and are reset with it).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        inspector: SceneGraphInspector,
        names: list[str],
        robot: ModelInstanceIndex,
    ):
        self._plant = plant
        self._bodies = {
            name: plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(name))[0])
            for name in names
        }
        # Each proximity geometry's mover: the robot, an object, or none (anchored).
        self._owner: dict[GeometryId, str] = {}
        owners = {body.index(): name for name, body in self._bodies.items()}
        for body_index in plant.GetBodyIndices(robot):
            owners[body_index] = ROBOT
        for body_index, owner in owners.items():
            frame = plant.GetBodyFrameIdOrThrow(body_index)
            for geometry in inspector.GetGeometries(frame, Role.kProximity):
                self._owner[geometry] = owner
        self.reset()

    def reset(self) -> None:
        self._at_rest = {name: 0 for name in self._bodies}

    def sleeping(self, plant_context: Context) -> list[str]:
        return [name for name, body in self._bodies.items() if body.is_locked(plant_context)]

    def _near_movers(self, plant_context: Context, query: QueryObject) -> set[str]:
        """The objects within WAKE_DISTANCE of the robot or of an awake object."""
        near: set[str] = set()
        awake = {name for name, body in self._bodies.items() if not body.is_locked(plant_context)}
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(WAKE_DISTANCE):
            a, b = self._owner.get(pair.id_A), self._owner.get(pair.id_B)
            if a is None or b is None or a == b:
                continue
            for this, other in ((a, b), (b, a)):
                if this != ROBOT and (other == ROBOT or other in awake):
                    near.add(this)
        return near

    def update(self, plant_context: Context, query: QueryObject) -> None:
        """Wakes the sleepers a mover comes near; puts to sleep the objects that have been
        at rest for REST_CHECKS checks with no mover near."""
        near = self._near_movers(plant_context, query)
        for name, body in self._bodies.items():
            if body.is_locked(plant_context):
                if name in near:
                    body.Unlock(plant_context)
                    self._at_rest[name] = 0
                continue
            V = self._plant.EvalBodySpatialVelocityInWorld(plant_context, body)
            still = max(np.abs(V.translational()).max(), np.abs(V.rotational()).max())
            self._at_rest[name] = self._at_rest[name] + 1 if still < REST_SPEED else 0
            if self._at_rest[name] >= REST_CHECKS and name not in near:
                body.Lock(plant_context)

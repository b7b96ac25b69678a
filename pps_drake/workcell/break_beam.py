"""The gripper's break-beam sensor (grasp paper §I: the Palmar reflex is triggered "as the
object goes between the grippers")."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import GeometryId, QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Body
from pydrake.systems.framework import BasicVector, Context, LeafSystem

NEAR_SLACK = 1e-6  # m added to the first look's reach, against rounding


class BreakBeam(LeafSystem):
    """True when anything but the gripper itself crosses the segment between the fingertips.

    The beam runs from an emitter on one fingertip pad to a receiver on the other, both
    given in the pads' body frames (``p_LE``, ``p_RE``, m). The segment is sampled at
    ``samples`` interior points; the beam is broken when any point lies inside (signed
    distance ≤ 0) a proximity geometry that is not one of the gripper's own.

    Input ``geometry_query``: SceneGraph's query object. Output ``beam_broken``: [0.] or [1.].
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        left_pad: Body,
        p_LE: np.ndarray,
        right_pad: Body,
        p_RE: np.ndarray,
        gripper_geometries: set[GeometryId],
        samples: int = 12,
    ):
        super().__init__()
        self._left_frame = plant.GetBodyFrameIdOrThrow(left_pad.index())
        self._right_frame = plant.GetBodyFrameIdOrThrow(right_pad.index())
        self._p_LE = np.asarray(p_LE, dtype=float)
        self._p_RE = np.asarray(p_RE, dtype=float)
        self._ignored = set(gripper_geometries)
        # Interior points only: the pads themselves are gripper geometry anyway.
        self._fractions = (np.arange(samples) + 0.5) / samples
        self._query_port = self.DeclareAbstractInputPort(
            "geometry_query", plant.get_geometry_query_input_port().Allocate()
        )
        self.DeclareVectorOutputPort("beam_broken", 1, self._calc_beam_broken)

    def get_geometry_query_input_port(self):
        return self._query_port

    def beam_endpoints(self, query: QueryObject) -> tuple[np.ndarray, np.ndarray]:
        """World positions (m) of the emitter and receiver."""
        X_WL: RigidTransform = query.GetPoseInWorld(self._left_frame)
        X_WR: RigidTransform = query.GetPoseInWorld(self._right_frame)
        return X_WL @ self._p_LE, X_WR @ self._p_RE

    def is_broken(self, query: QueryObject) -> bool:
        return bool(self.breakers(query, first=True))

    def breakers(self, query: QueryObject, first: bool = False) -> set[GeometryId]:
        """The geometries (not the gripper's) that cross the beam; with ``first``, stops at
        the first found. The experimenter uses it to tell what broke the beam."""
        found: set[GeometryId] = set()
        p_WE, p_WR = self.beam_endpoints(query)
        # Signed distance is 1-Lipschitz: a geometry holding a point of the beam lies within
        # half the beam's length of its middle. Most of the time nothing but the gripper does.
        # (Exact for the primitives the bundled models use; a mesh that is not watertight has
        # no such bound.)
        middle, half = (p_WE + p_WR) / 2, float(np.linalg.norm(p_WR - p_WE)) / 2
        near = query.ComputeSignedDistanceToPoint(middle, threshold=half + NEAR_SLACK)
        if all(hit.id_G in self._ignored for hit in near):
            return found
        for s in self._fractions:
            p_WQ = p_WE + s * (p_WR - p_WE)
            for hit in query.ComputeSignedDistanceToPoint(p_WQ, threshold=0.0):
                if hit.id_G not in self._ignored:
                    found.add(hit.id_G)
                    if first:
                        return found
        return found

    def _calc_beam_broken(self, context: Context, output: BasicVector) -> None:
        query = self._query_port.Eval(context)
        output.SetAtIndex(0, 1.0 if self.is_broken(query) else 0.0)

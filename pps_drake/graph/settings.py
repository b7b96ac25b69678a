"""A graph build's settings (``BuildSettings``): the kind, sampling, node count, radius and
swept regions, from the scenario's ``graph:`` defaults and the command's flags
(``for_scenario``), checked before anything is built."""

from __future__ import annotations

from dataclasses import dataclass

from pps_drake.graph.checkpoint import BuildError
from pps_drake.graph.percepts import FRAME_STEP
from pps_drake.graph.pps_graph import KINDS, SWEPT_METHODS
from pps_drake.workcell.scenario import GraphDefaults, Scenario

SAMPLING = (
    "uniform",
    "hand-in-view",
    "hand-in-every-view",
    "hand-near-surface",
    "natural-near-surface",
)


@dataclass
class BuildSettings:
    """What the graph is made of. ``nodes`` applies to sampled graphs; ``radius`` (rad), when
    set, replaces the k-nearest-neighbour rule (the grasp paper's variant). ``swept``:
    "exact", "hull", or "none" for a graph planned from node percepts alone (grasp paper).
    A scenario's own choices are ``Scenario.graph`` (``for_scenario``)."""

    kind: str = "sampled"
    nodes: int = 1001
    k: int = 5
    radius: float | None = None
    swept: str = "exact"
    seed: int = 0
    # "uniform" (Experiment 1); "hand-in-view": a sample is kept only where the agent sees
    # its own gripper in at least one camera (G(I) of HAND_IN_VIEW_PIXELS or more);
    # "hand-in-every-view": only where it sees it in every camera; "hand-near-surface":
    # most nodes where a depth camera sees the hand near the surface beneath it
    # (sample_near_surface, perception.masks.surface_gap); "natural-near-surface": every
    # node babbled within ``sigma`` rad of the Learning Graph's postures, where a depth
    # camera sees the hand near the surface beneath it (sample_around).
    sampling: str = "uniform"
    sigma: float = GraphDefaults.sigma
    # Also keep the moments of the rest of the robot (CameraPercepts.arm_moments), from
    # which the agent adds learning.features.ARM_CONTACT to its feature sets.
    arm_moments: bool = False
    # rad between the kinematic frames a sampled graph's swept regions and moments are
    # made from (graph.percepts.interpolation_frames); the Learning Graph's come from videos.
    frame_step: float = FRAME_STEP

    def check(self) -> None:
        if self.kind not in KINDS:
            raise BuildError(f"kind {self.kind!r}: expected one of {KINDS}")
        if self.swept not in SWEPT_METHODS:
            raise BuildError(f"swept {self.swept!r}: expected one of {SWEPT_METHODS}")
        if self.kind == "sampled" and self.nodes < 2:
            raise BuildError(f"nodes {self.nodes}: a sampled graph needs at least 2")
        if self.sampling not in SAMPLING:
            raise BuildError(f"sampling {self.sampling!r}: expected one of {SAMPLING}")
        if self.k < 1:
            raise BuildError(f"k {self.k}: expected at least 1")
        if self.kind == "sampled" and self.radius is None and self.k >= self.nodes:
            raise BuildError(
                f"k {self.k}: a node of {self.nodes} has only {self.nodes - 1} others to join; "
                f"expected k below nodes"
            )
        if self.radius is not None and not self.radius > 0:
            raise BuildError(f"radius {self.radius}: expected a positive distance (rad)")
        if self.arm_moments and self.swept != "exact":
            raise BuildError(f"arm_moments needs swept 'exact', not {self.swept!r}")
        if not self.sigma > 0:
            raise BuildError(f"sigma {self.sigma}: expected a positive angle (rad)")
        if not self.frame_step > 0:
            raise BuildError(f"frame_step {self.frame_step}: expected a positive angle (rad)")


def for_scenario(scenario: Scenario, **overrides) -> BuildSettings:
    """The settings of ``scenario``'s own graph (``Scenario.graph``), with ``overrides``
    (None values ignored). A ``k`` given without a ``radius`` selects the k-nearest-neighbour
    rule even where the scenario joins nodes by radius."""
    given = {key: value for key, value in overrides.items() if value is not None}
    defaults = scenario.graph
    if "k" in given and "radius" not in given:
        given["radius"] = None
    settings = BuildSettings(
        nodes=defaults.nodes,
        k=defaults.k,
        radius=defaults.radius or None,
        sampling=defaults.sampling,
        swept=defaults.swept,
        sigma=defaults.sigma,
    )
    for key, value in given.items():
        setattr(settings, key, value)
    return settings

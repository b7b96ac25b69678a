"""What the agent sees while it builds the graph: node percepts P(n_i, c) and the frames of
the videos V(e_ij, c) from which swept regions G(e_ij, c) come (reach paper §I.C, eq. 1).

Everything is rendered in the scenario's workcell with no foreground objects, through the
same noisy cameras the agent uses later, and segmented with the agent's own perception
(``perception.masks``). Camera poses never leave the renderer.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from pps_drake.perception.masks import (
    arm_segment,
    gripper_segment,
    hand_centre,
    swept_hull,
    without_depth_edges,
)
from pps_drake.workcell.scenario import ARM_DOF, Scenario
from pps_drake.workcell.workcell import (
    ROBOT,
    FixDefaultCommands,
    GetPlant,
    MakeWorkcell,
    finger_positions,
)

# Frames of the kinematic "video" are at most this far apart in joint space (rad); the
# region between consecutive frames is filled by their convex hull. (The Learning Graph's
# videos move at most 0.5/15 rad per frame in any joint.) Graph files whose settings name no
# frame_step were built at 0.2 rad, which measured coarser (results/NOTES.md).
FRAME_STEP = 0.1
MOMENTS = 16  # parts of a move told apart in CameraPercepts.moments (bits of a uint16)
# Simulated videos (Learning Graph): joint-space speed of the commanded motion (rad/s),
# frame rate (1/s) and settling time at the end of the move (s).
VIDEO_SPEED = 0.5
VIDEO_FPS = 15.0
VIDEO_SETTLE = 0.3
VIDEO_CONTROL_PERIOD = 0.01  # s between updates of the commanded interpolation


@dataclass
class NodeView:
    """One camera's percept at a node."""

    rgb: np.ndarray
    gripper: np.ndarray
    depth: np.ndarray | None = None
    hand_centre: tuple[float, float, float] | None = None


class PerceptRenderer:
    """Renders the object-free workcell at given arm configurations and times.

    The image noise of a frame depends on the simulation time it is rendered at, so every
    item of a build gets its own, fixed time stamp and the build is reproducible.
    """

    def __init__(self, scenario: Scenario):
        empty = copy.deepcopy(scenario)
        empty.objects = {}
        self.scenario = empty
        self.workcell = MakeWorkcell(empty)
        self.context = self.workcell.CreateDefaultContext()
        FixDefaultCommands(self.workcell, self.context, empty)
        self._plant = GetPlant(self.workcell)
        self._robot = self._plant.GetModelInstanceByName(ROBOT)
        self._fingers = finger_positions(1.0)
        self.cameras = list(empty.cameras)

    def set_arm(self, context, q: np.ndarray) -> np.ndarray:
        """Puts the arm at q (gripper open) in ``context``; returns the robot's positions."""
        full = np.r_[q[:ARM_DOF], self._fingers]
        self._plant.SetPositions(
            self._plant.GetMyMutableContextFromRoot(context), self._robot, full
        )
        return full

    def _pose(self, q: np.ndarray, time: float) -> None:
        self.context.SetTime(time)
        self.set_arm(self.context, q)

    def rgb(self, camera: str) -> np.ndarray:
        """The current colour image of ``camera``."""
        return np.array(
            self.workcell.GetOutputPort(f"{camera}.rgb_image").Eval(self.context).data[..., :3]
        )

    def observe(self, q: np.ndarray, time: float) -> dict[str, NodeView]:
        """P(n, c) for every camera with the arm at q: colour, G(I), and depth and the hand
        centre c = (u, v, d) for depth cameras (its depth read off silhouette edges)."""
        self._pose(q, time)
        views = {}
        for camera in self.cameras:
            rgb = self.rgb(camera)
            view = NodeView(rgb=rgb, gripper=gripper_segment(rgb))
            if self.scenario.cameras[camera].depth:
                port = self.workcell.GetOutputPort(f"{camera}.depth_image")
                view.depth = np.array(port.Eval(self.context).data[..., 0])
                view.hand_centre = hand_centre(view.gripper, without_depth_edges(view.depth))
            views[camera] = view
        return views

    def gripper_masks(self, q: np.ndarray, time: float) -> dict[str, np.ndarray]:
        """G(I) in every camera with the arm at q."""
        self._pose(q, time)
        return {camera: gripper_segment(self.rgb(camera)) for camera in self.cameras}

    def gripper_and_depth(self, q: np.ndarray, time: float) -> dict[str, np.ndarray]:
        """G(I) in every camera, and each depth camera's depth image (``{camera}/depth``),
        with the arm at q."""
        arrays = self.gripper_masks(q, time)
        for camera in self.cameras:
            if self.scenario.cameras[camera].depth:
                port = self.workcell.GetOutputPort(f"{camera}.depth_image")
                arrays[f"{camera}/depth"] = np.array(port.Eval(self.context).data[..., 0])
        return arrays

    def frame_masks(
        self, q: np.ndarray, time: float, background: dict[str, np.ndarray]
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """G(I) and the rest of the robot (``arm_segment``) in every camera with the arm
        at q, against each camera's ``background``."""
        self._pose(q, time)
        gripper, arm = {}, {}
        for camera in self.cameras:
            rgb = self.rgb(camera)
            gripper[camera] = gripper_segment(rgb)
            arm[camera] = arm_segment(rgb, background[camera], gripper[camera])
        return gripper, arm


def interpolation_frames(
    q_i: np.ndarray, q_j: np.ndarray, frame_step: float = FRAME_STEP
) -> np.ndarray:
    """Interior configurations of the linear interpolation q_i -> q_j, at most
    ``frame_step`` apart (rad); endpoints excluded."""
    segments = max(1, int(np.ceil(np.linalg.norm(q_j - q_i) / frame_step)))
    s = np.arange(1, segments) / segments
    return q_i + s[:, None] * (q_j - q_i)


def moment_codes(parts: list[np.ndarray]) -> np.ndarray:
    """Successive masks of one move, in order, as one uint16 image: the masks are split into
    at most MOMENTS consecutive groups and bit k marks the pixels of group k."""
    codes = np.zeros(parts[0].shape, np.uint16)
    for k, group in enumerate(np.array_split(np.arange(len(parts)), min(MOMENTS, len(parts)))):
        codes |= np.logical_or.reduce([parts[p] for p in group]).astype(np.uint16) << k
    return codes


def kinematic_swept(
    renderer: PerceptRenderer,
    q_i: np.ndarray,
    q_j: np.ndarray,
    g_i: dict[str, np.ndarray],
    g_j: dict[str, np.ndarray],
    time: float,
    frame_step: float = FRAME_STEP,
    arm: tuple[dict, dict, dict] | None = None,
) -> dict[str, np.ndarray]:
    """Moment codes of e_ij (see ``moment_codes``) from frames rendered along the
    interpolation: each part is the convex hull of two consecutive frames (the stored node
    masks at the ends), so ``codes != 0`` is G(e_ij, c), their union (eq. 1).

    With ``arm`` = (background, arm mask at n_i, arm mask at n_j), each a map from camera,
    also the arm's moment codes under ``{camera}/arm``: part k is the union of the arm's
    masks in frames k and k + 1 (an arm is no convex shape), in the gripper's parts."""
    frames, arms = [g_i], ([arm[1]] if arm else [])
    for f, q in enumerate(interpolation_frames(q_i, q_j, frame_step)):
        if arm:
            gripper, arm_masks = renderer.frame_masks(q, time + 1e-3 * f, arm[0])
            arms.append(arm_masks)
        else:
            gripper = renderer.gripper_masks(q, time + 1e-3 * f)
        frames.append(gripper)
    frames.append(g_j)
    codes = {
        camera: moment_codes(
            [swept_hull(a[camera], b[camera]) for a, b in zip(frames[:-1], frames[1:], strict=True)]
        )
        for camera in renderer.cameras
    }
    if arm:
        arms.append(arm[2])
        for camera in renderer.cameras:
            codes[f"{camera}/arm"] = moment_codes(
                [a[camera] | b[camera] for a, b in zip(arms[:-1], arms[1:], strict=True)]
            )
    return codes


class VideoRecorder:
    """Simulated videos V(e_ij, c): the arm driven along an edge by the workcell's own
    controller while every camera records at ``VIDEO_FPS`` (Learning Graph, §II.B)."""

    def __init__(self, scenario: Scenario):
        self.renderer = PerceptRenderer(scenario)
        self.workcell = self.renderer.workcell
        self.simulator = Simulator(self.workcell, self.renderer.context)
        self.context = self.simulator.get_mutable_context()
        self._command = self.workcell.GetInputPort(f"{ROBOT}.position")
        self._interpolator = self.workcell.GetSubsystemByName("desired_state")
        self._pristine = self.context.Clone()

    def _start_at(self, q: np.ndarray, start_time: float) -> None:
        """Every video starts from the same pristine state, so no video depends on the one
        before it (a resumed build records the same videos)."""
        self.context.SetTimeStateAndParametersFrom(self._pristine)
        self.context.SetTime(start_time)
        full = self.renderer.set_arm(self.context, q)
        self._interpolator.set_initial_position(
            self._interpolator.GetMyMutableContextFromRoot(self.context), full
        )
        self._command.FixValue(self.context, q)
        self.simulator.Initialize()

    def swept(
        self,
        q_i: np.ndarray,
        q_j: np.ndarray,
        start_time: float,
        background: dict[str, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """Records the move q_i -> q_j; returns the moment codes of the frames' gripper masks
        (``moment_codes``; ``codes != 0`` is their union), and with each camera's
        ``background`` those of the arm's masks too (``arm_segment``), under
        ``{camera}/arm``."""
        self._start_at(q_i, start_time)
        duration = max(np.abs(q_j - q_i).max() / VIDEO_SPEED, 0.2)
        total = duration + VIDEO_SETTLE
        frames = {camera: [] for camera in self.renderer.cameras}
        arms = {camera: [] for camera in self.renderer.cameras}
        steps = int(np.ceil(total / VIDEO_CONTROL_PERIOD))
        next_frame = 0.0
        for k in range(steps + 1):
            t = k * VIDEO_CONTROL_PERIOD
            self._command.FixValue(self.context, q_i + min(t / duration, 1.0) * (q_j - q_i))
            self.simulator.AdvanceTo(start_time + t)
            if t + 1e-9 >= next_frame:
                next_frame += 1.0 / VIDEO_FPS
                for camera in self.renderer.cameras:
                    rgb = self.renderer.rgb(camera)
                    frames[camera].append(gripper_segment(rgb))
                    if background is not None:
                        arms[camera].append(
                            arm_segment(rgb, background[camera], frames[camera][-1])
                        )
        codes = {camera: moment_codes(masks) for camera, masks in frames.items()}
        if background is not None:
            codes.update({f"{camera}/arm": moment_codes(m) for camera, m in arms.items()})
        return codes

"""One carry-and-place trial (Experiment 3, ours: the grasp paper's §III "ungrasp" and §VII's
"larger tasks"), judged by ground truth.

The block and a flat mark lie apart on the table; the agent (``Task("place", ...)``,
``agent.place``) grasps the block, carries it along the PPS Graph to where it sees the mark,
lowers it, lets go, lifts its hand and looks. The experimenter watches the plant: the grasp
as in a grasp trial (``grasp_trial``), whether the block left the hand before the agent let
go, and where the block came to rest against the mark.
"""

from __future__ import annotations

import numpy as np

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments.grasp_trial import (
    GraspSetting,
    grasp_placement,
    grasp_record,
    simulate_trial,
)
from pps_drake.experiments.results import ExperimentError, pose_to_list
from pps_drake.experiments.world import resimulated_if_diverged
from pps_drake.workcell.scenario import ObjectPlacement

MARK = "blue_mark"  # the flat disc (pps_drake/data/objects/blue_mark.sdf), 8 cm across
MARK_APART = 0.15  # m: the mark's centre at least this far from the block's
PLACE_TOLERANCE = 0.03  # m: a placed block's centre lies this near the mark's, seen from above
DROP_DISTANCE = 0.06  # m: a held block's centre lies nearer the fingertips (held by its top,
# 1.5-4 cm); one farther has left the hand
UPRIGHT_DEG = 10.0  # a placed block stands within this of upright
AT_REST = 0.02  # m/s: a placed block moves slower than this at the end
SETTLE = 1.0  # s the experimenter waits after the agent is done before judging the place
PHASES = ("arrived", "retreated", "lowered")  # the agent's sync points in a place trial


def place_placements(
    setting: GraspSetting,
    rng: np.random.Generator,
    mark_rng: np.random.Generator,
    mark: ObjectPlacement | None = None,
) -> tuple[ObjectPlacement, ObjectPlacement]:
    """The block as a grasp trial places it from ``rng`` (``grasp_placement``: with the
    same generator, where Experiment 2's trial puts it), then the mark uniform in the same
    region from ``mark_rng``, MARK_APART or more from the block and in the camera's view.
    A ``mark`` given (the scenario's) stays, and the block is drawn again until it lies
    apart from it."""
    block = grasp_placement(setting, rng)
    for _ in range(1000):
        if mark is not None:
            if np.hypot(mark.x - block.x, mark.y - block.y) >= MARK_APART:
                return block, mark
            block = grasp_placement(setting, rng)
            continue
        x, y = mark_rng.uniform(setting.lower, setting.upper)
        drawn = ObjectPlacement(x=float(x), y=float(y), yaw=0.0)
        if np.hypot(x - block.x, y - block.y) >= MARK_APART and in_view(setting, drawn):
            return block, drawn
    raise ExperimentError(
        f"no placement of the block and the mark found {100 * MARK_APART:.0f} cm or more "
        f"apart in the placement region {setting.region()}"
    )


def in_view(setting: GraspSetting, mark: ObjectPlacement) -> bool:
    """Whether the mark's centre, on the table, lies inside the depth camera's image
    (the experimenter's camera model: its pose and intrinsics)."""
    config = setting.scenario.cameras[sorted(setting.graph.cameras)[0]]
    color, _ = config.MakeCameras()
    core = color.core()
    X_WC = config.X_PB.GetDeterministicValue() @ core.sensor_pose_in_camera_body()
    p_C = X_WC.inverse() @ np.array([mark.x, mark.y, setting.scenario.table_top_height])
    if p_C[2] <= 0:
        return False
    K = core.intrinsics()
    u = K.focal_x() * p_C[0] / p_C[2] + K.center_x()
    v = K.focal_y() * p_C[1] / p_C[2] + K.center_y()
    margin = 3  # pixels: the whole centre, not its edge
    return margin <= u <= K.width() - margin and margin <= v <= K.height() - margin


@resimulated_if_diverged
def run_place_trial(
    setting: GraspSetting,
    knowledge: Knowledge,
    task: Task,
    block: ObjectPlacement,
    mark: ObjectPlacement,
) -> dict:
    """One trial with the block and the mark placed; the agent's account and the ground
    truth of the grasp and of the place (``place_truth``)."""
    objects = {setting.target: block, MARK: mark}
    trial = simulate_trial(setting, knowledge, task, objects, PHASES)
    record = grasp_record(setting, trial, task, block)
    world = trial.world
    world.advance(SETTLE)  # the agent holds still; the block comes to rest
    body = world.plant.GetBodyByName(setting.target)
    speed = np.linalg.norm(
        world.plant.EvalBodySpatialVelocityInWorld(world.plant_context, body).translational()
    )
    record["mark_placement"] = [mark.x, mark.y]
    carried = trial.passed >= len(PHASES)  # the agent lowers only after a carry
    frames = {k: v for k, v in trial.frames.items() if carried or k != "lowered"}
    poses = world.poses()
    frames["settled"] = (poses[setting.target],)
    record["truth"] |= place_truth(
        frames, trial.watcher.p_BC, poses[MARK], float(speed), record["truth"]
    )
    return record


def place_truth(frames: dict, p_BC: np.ndarray, X_mark, speed: float, grasp_truth: dict) -> dict:
    """The experimenter's account of the carry and place: ``carried`` (the agent lowered the
    block, a sync point it passes only after a carry), ``dropped`` (a carried grasp whose
    block had left the hand by the end of the lowering, before the agent let go: its centre
    more than DROP_DISTANCE from the fingertips), ``place`` (a carried grasp not dropped, and SETTLE
    after the agent was done, ``frames["settled"]``, the block at rest, upright, its centre
    within PLACE_TOLERANCE of the mark's seen from above) and the distance
    ``place_error_cm`` between those centres."""
    X_end = frames["settled"][0]
    centre = X_end @ p_BC
    error = float(np.linalg.norm(centre[:2] - X_mark.translation()[:2]))
    tilt = float(np.degrees(np.arccos(np.clip(X_end.rotation().matrix()[2, 2], -1.0, 1.0))))
    carried = "lowered" in frames
    dropped, lowered = False, {}
    if carried:
        X_l, X_WG_l, _ = frames["lowered"]
        lowered = {
            "pose_retreated": pose_to_list(frames["retreated"][0]),
            "pose_lowered": pose_to_list(X_l),
            "hand_lowered": pose_to_list(X_WG_l),
        }
    held = carried and bool(grasp_truth.get("grasp"))  # the carry began with a grasp
    if held:
        X_l, X_WG_l, _ = frames["lowered"]
        from_tips = float(np.linalg.norm(X_WG_l.inverse() @ (X_l @ p_BC)))
        lowered["held_distance_cm"] = 100 * from_tips
        dropped = from_tips > DROP_DISTANCE
    stands = error <= PLACE_TOLERANCE and tilt <= UPRIGHT_DEG and speed < AT_REST
    return {
        "carried": carried,
        "dropped": dropped,
        "place": bool(held and not dropped and stands),
        "place_error_cm": 100 * error,
        "place_tilt_deg": tilt,
        "place_speed": speed,
        "pose_settled": pose_to_list(X_end),
        "mark_end": pose_to_list(X_mark),
        **lowered,
    }

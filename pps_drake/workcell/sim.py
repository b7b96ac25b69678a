"""``pps-drake sim``: the workcell driven through a short scripted arm motion.

No agent here: a trajectory source sweeps the arm out and back in joint space while the
gripper stays open, and the final camera images are written as PNG files.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import cv2
import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from pps_drake.workcell.scenario import Scenario
from pps_drake.workcell.workcell import ROBOT, MakeWorkcell

# Joint-space excursion of the scripted motion from the initial configuration (rad).
SCRIPTED_EXCURSION = np.array([0.35, 0.15, 0.0, -0.25, 0.0, 0.2, 0.3])


def ScriptedMotion(q0, duration: float) -> PiecewisePolynomial:
    """Out to q0 + SCRIPTED_EXCURSION in the first half of ``duration`` (s), back in the
    second, by linear interpolation in joint space (the PPS Graph's way of moving)."""
    q0 = np.asarray(q0, dtype=float)
    times = [0.0, duration / 2, duration]
    knots = np.column_stack([q0, q0 + SCRIPTED_EXCURSION, q0])
    return PiecewisePolynomial.FirstOrderHold(times, knots)


def MakeScriptedSimulation(
    scenario: Scenario, duration: float, meshcat: Meshcat | None = None
) -> tuple[Diagram, Diagram]:
    """The workcell with a scripted arm motion and an open gripper: (diagram, workcell)."""
    builder = DiagramBuilder()
    workcell = builder.AddNamedSystem("workcell", MakeWorkcell(scenario, meshcat))
    motion = builder.AddNamedSystem(
        "scripted_motion",
        TrajectorySource(ScriptedMotion(scenario.initial_arm_position, duration)),
    )
    gripper = builder.AddNamedSystem("gripper_open", ConstantVectorSource([1.0]))
    ungrasp = builder.AddNamedSystem("no_ungrasp", ConstantVectorSource([0.0]))
    builder.Connect(motion.get_output_port(), workcell.GetInputPort(f"{ROBOT}.position"))
    builder.Connect(gripper.get_output_port(), workcell.GetInputPort("gripper.opening"))
    builder.Connect(ungrasp.get_output_port(), workcell.GetInputPort("gripper.ungrasp"))
    for i in range(workcell.num_output_ports()):
        builder.ExportOutput(workcell.get_output_port(i), workcell.get_output_port(i).get_name())
    return builder.Build(), workcell


def WriteCameraImages(diagram: Diagram, context, scenario: Scenario, out: Path) -> list[Path]:
    """Writes each camera's colour image as PNG, and a depth camera's depth as 16-bit
    millimetres (``depth_millimetres``) with a view of it for people (``depth_view``)."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, config in scenario.cameras.items():
        if config.rgb:
            rgba = diagram.GetOutputPort(f"{name}.rgb_image").Eval(context).data
            path = out / f"{name}_color.png"
            _write_png(path, cv2.cvtColor(np.asarray(rgba)[:, :, :3], cv2.COLOR_RGB2BGR))
            written.append(path)
        if config.depth:
            depth = np.asarray(diagram.GetOutputPort(f"{name}.depth_image").Eval(context).data)
            depth = depth[:, :, 0]
            path = out / f"{name}_depth.png"
            _write_png(path, depth_millimetres(depth))
            view = out / f"{name}_depth_view.png"
            _write_png(view, depth_view(depth))
            written += [path, view]
    return written


def _write_png(path: Path, image: np.ndarray) -> None:
    """``cv2.imwrite``, which says only False when it cannot write (a name too long, a
    folder gone): raised as the OSError it met, naming the file."""
    if not cv2.imwrite(str(path), image):
        error = errno.ENAMETOOLONG if len(path.name.encode()) > 255 else errno.EIO
        raise OSError(error, f"{os.strerror(error)} (OpenCV wrote no image)", str(path))


TOO_FAR_MM = 65535  # Drake's ImageDepth16U: 0 too close, 65535 too far


def depth_millimetres(depth: np.ndarray) -> np.ndarray:
    """Depth (float32 m; 0 too close, inf too far) as 16-bit millimetres in Drake's
    ImageDepth16U convention: 0 too close, 65535 too far or beyond 65.5 m."""
    mm = np.where(np.isfinite(depth), depth * 1000.0, TOO_FAR_MM)
    return np.clip(np.round(mm), 0, TOO_FAR_MM).astype(np.uint16)


def depth_view(depth: np.ndarray) -> np.ndarray:
    """Depth for people: 8-bit grey, near bright and far dark over the image's own range
    of returns, black where the camera returned nothing."""
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return np.zeros(depth.shape, np.uint8)
    near, far = float(depth[valid].min()), float(depth[valid].max())
    scale = 1.0 / max(far - near, 1e-6)
    grey = np.where(valid, 255 - 200 * (np.where(valid, depth, near) - near) * scale, 0)
    return grey.astype(np.uint8)


def RunScriptedSimulation(
    scenario: Scenario, duration: float, out: Path, meshcat: Meshcat | None = None
) -> list[Path]:
    """Simulates ``duration`` seconds of scripted motion and writes the final images."""
    diagram, _ = MakeScriptedSimulation(scenario, duration, meshcat)
    simulator = Simulator(diagram)
    if meshcat is not None:
        simulator.set_target_realtime_rate(1.0)  # so that a person can watch it
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return WriteCameraImages(diagram, simulator.get_context(), scenario, out)

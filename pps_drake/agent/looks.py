"""What a look of a grasp trial gives the agent: the target as seen (``TargetView``), one
look of the servo's final move (``ServoLook``) and one of the wrist sweep (``WristLook``).
Plain records over the camera's images; ``agent.grasp_planner`` makes them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pps_drake.perception.masks import hand_centre, without_depth_edges


@dataclass
class TargetView:
    """The target as the agent sees it in its one RGB-D camera: mask t, depth image I_0 and
    centre c_t = (u, v, d) (§IV)."""

    mask: np.ndarray
    depth: np.ndarray
    centre: np.ndarray  # (3,), NaN when the target has no valid depth

    @classmethod
    def from_image(cls, mask: np.ndarray, depth: np.ndarray) -> TargetView:
        """From the target's mask and the raw depth image, read off silhouette edges."""
        depth = without_depth_edges(depth)
        centre = hand_centre(mask, depth)
        return cls(mask, depth, np.array(centre if centre is not None else (np.nan,) * 3))


@dataclass
class ServoLook:
    """One look of the closed-loop final move: the hand's tip half ``seen`` (scaled
    (u, v, d)) ``error`` pixels from the goal, and the configuration it moves to next."""

    seen: np.ndarray
    error: float
    q_next: np.ndarray


@dataclass
class WristLook:
    """One look of the wrist sweep: the line between the fingers at ``angle`` (rad, in the
    plane across the fingers, ``planning.wrist``), seen ``weight`` pixels long, and the
    finger vector (scaled (u, v, d)) that defines the plane."""

    angle: float
    weight: float
    finger: np.ndarray

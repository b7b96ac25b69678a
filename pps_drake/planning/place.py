"""Carrying a grasped object to a mark and placing it there (ours, beyond the grasp paper:
its §III "ungrasp" and §VII's "larger tasks").

Plain numpy over what the agent sees in its one RGB-D camera, in the planner's scaled
(u, v, d) (``planning.grasp.scaled``): which object of a look is a flat mark, where a block
standing on a mark would be seen, the node its hand carries the block to, and whether a block
the agent let go of stands on the mark. Nothing here knows a camera pose or an object's size.
"""

from __future__ import annotations

import numpy as np

from pps_drake.planning.grasp import halfway_down, scaled

FLAT_RISE = 0.015  # m: an object whose pixels rise less above its surface (RISE_SHARE) is flat
RISE_SHARE = 0.9  # the share of an object's pixels below its rise (its highest are noise)
PLACE_SHARE = 0.75  # of the mark's seen radius: a block whose base lies within it is placed
FIRM = 0.5  # of the commanded opening: fingers the reflex holds this far apart or more hold
# something across its faces (less: by an edge or a corner, or nothing)


def rise(
    mask: np.ndarray, depth: np.ndarray, surface: np.ndarray, share: float = RISE_SHARE
) -> float | None:
    """How far (m, along the pixels' rays) ``mask``'s pixels with valid depth stand above the
    surface 1/d = a u + b v + c (``perception.masks.surface_fit``): the ``share`` quantile
    of their rises, so that a few pixels of noise at its edge do not raise a flat object;
    None without a pixel of valid depth."""
    vs, us = np.nonzero(mask & np.isfinite(depth) & (depth > 0))
    if not len(us):
        return None
    d = depth[vs, us].astype(np.float64)
    beneath = 1.0 / (np.column_stack([us, vs, np.ones(len(us))]) @ surface)
    return float(np.quantile(beneath - d, share))


def height(along_ray: float, up: np.ndarray) -> float:
    """A rise read along a pixel's ray (``rise``) as a height across the surface, whose unit
    normal towards the camera is ``up`` (scaled (u, v, d)): its share along the ray, so that
    an object's height reads the same wherever it stands, however slant the camera sees the
    surface there."""
    return float(along_ray * abs(np.asarray(up, float)[2]))


def base_point(top: np.ndarray, up: np.ndarray, surface: np.ndarray, k: float) -> np.ndarray | None:
    """Where an object whose top's centre is ``top`` (u, v, d) meets the surface beneath it,
    going down against ``up`` (scaled (u, v, d), the surface's normal towards the camera):
    twice ``planning.grasp.halfway_down``'s middle less the top. None where the line misses
    the surface."""
    middle = halfway_down(top, -np.asarray(up, float), surface, k)
    if middle is None:
        return None
    return 2 * middle - np.asarray(top, float)


def rise_at(mark: np.ndarray, top: np.ndarray, base: np.ndarray, k: float) -> np.ndarray:
    """A block's rise from its base to its top's centre, both (u, v, d) as the first look saw
    it standing, as it would be seen standing on the mark (u, v, d), in scaled (u, v, d): its
    image part scaled by the ratio of the depths (a pinhole sees a length at depth d as
    1/d), its depth part as it was."""
    rise = scaled(top, k) - scaled(base, k)
    rise[:2] *= base[2] / mark[2]
    return rise


def carry_goal(mark: np.ndarray, top: np.ndarray, base: np.ndarray, k: float) -> np.ndarray:
    """Where the hand's tip half must be seen (scaled (u, v, d)) for the block it holds to
    stand on the mark: the mark's centre raised half the block's rise (``rise_at``). The
    grasp brought the tip half to the block's middle
    (``agent.grasp_planner.GraspPlanner.grasp_point``): held, the block's middle lies there;
    where it hangs otherwise, the lowering finds it (``agent.place``)."""
    return scaled(mark, k) + rise_at(mark, top, base, k) / 2


def level_nodes(fingers: np.ndarray, finger: np.ndarray, tilt_deg: float) -> np.ndarray:
    """The nodes (ascending) whose finger vectors (``fingers``, (N, 3) scaled (u, v, d))
    point within ``tilt_deg`` of ``finger``; a node whose finger vector is not seen is none
    of them."""
    fingers = np.asarray(fingers, float)
    norms = np.linalg.norm(fingers, axis=1) * np.linalg.norm(finger)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = (fingers @ np.asarray(finger, float)) / norms
    return np.flatnonzero(cos >= np.cos(np.radians(tilt_deg)))


def carry_node(tips: np.ndarray, goal: np.ndarray, nodes: np.ndarray) -> int | None:
    """The node of ``nodes`` whose stored tip half (``tips``, scaled (u, v, d) per node) lies
    nearest ``goal``; None when none has a tip half seen."""
    nodes = np.asarray(nodes, int)
    gaps = np.linalg.norm(tips[nodes] - np.asarray(goal, float), axis=1)
    gaps = np.where(np.isfinite(gaps), gaps, np.inf)
    if not len(nodes) or not np.isfinite(gaps.min()):
        return None
    return int(nodes[np.argmin(gaps)])


def mark_share(point_uv: np.ndarray, mark: np.ndarray) -> float:
    """How far out on the mark (its mask ``mark``, a disc seen at a slant: an ellipse) the
    image point ``point_uv`` (u, v) lies from the mark's centre, as a share of the mark's
    seen extent in that direction: 1 on its rim. A uniform ellipse of semi-axes a, b has
    the covariance diag(a², b²)/4 along its axes, so the share is √(dᵀ Σ⁻¹ d)/2 with Σ the
    covariance of the mask's pixels and d the point's offset from their mean; inf for a
    mark of fewer than 3 pixels."""
    vs, us = np.nonzero(mark)
    if len(us) < 3:
        return float("inf")
    pixels = np.column_stack([us, vs]).astype(np.float64)
    d = np.asarray(point_uv, float) - pixels.mean(axis=0)
    sigma = np.cov(pixels.T) + np.eye(2) / 12  # a pixel's own extent
    return float(np.sqrt(d @ np.linalg.solve(sigma, d)) / 2)


def on_mark(point_uv: np.ndarray, mark: np.ndarray, share: float = PLACE_SHARE) -> bool:
    """Whether a block's base seen at ``point_uv`` (u, v) stands on the mark: within
    ``share`` of the mark's seen extent from its centre (``mark_share``)."""
    return mark_share(point_uv, mark) <= share


def firm_grip(opening_measured: float, opening: float) -> bool:
    """Whether fingers the reflex holds closed, opened to ``opening`` before it closed them
    and now ``opening_measured`` open (the gripper's own sense, fractions of fully open),
    stand FIRM of the way apart or more: held apart across something's faces. On an edge or
    a corner of a block they close on past its width; on nothing, mostly to near 0. FIRM is
    fitted to the place trials' logs at development seeds 2-11 (judged by ground truth): of
    167 grasps, none held under half open placed its block, and 33 of the 35 placed were
    held at 0.5-0.7; it assumes an object at least half the hand's span. The caller checks
    that the hand closed at all (``agent.place``)."""
    return opening_measured >= FIRM * opening

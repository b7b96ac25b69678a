"""Binary image segments and the overlap features built on them (reach paper §I.C–D, §II.C).

Masks are ``bool`` arrays of shape (height, width). Images are ``uint8`` RGB arrays of shape
(height, width, 3); depth images are ``float32`` metres with non-finite or zero values where
the camera returned nothing.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage
from scipy.optimize import linear_sum_assignment

Mask = np.ndarray


def iou(a: Mask, b: Mask) -> float | None:
    """Intersection over union |A ∩ B| / |A ∪ B| (eq. 2); None when both are empty (eq. 8's
    special case: the IOU is undefined and no change is signalled)."""
    union = np.count_nonzero(a | b)
    if union == 0:
        return None
    return np.count_nonzero(a & b) / union


EDGE_TOLERANCE_PX = 1  # disagreements this near the first silhouette's edge are image noise


def tolerant_iou(before: np.ndarray, after: np.ndarray, px: int = EDGE_TOLERANCE_PX):
    """IOU(before, after) leaving out the pixels where the two disagree within ``px`` of
    the first silhouette's edge: image noise flips a silhouette's edge pixels from one look
    to the next, which at a few hundred pixels is a noticeable share of a small object; a
    move of the object changes pixels beyond its old edge. None when both are empty."""
    if not before.any() and not after.any():
        return None
    edge = near(before, px) & ~erode(before, px)
    ignore = (before ^ after) & edge
    union = (before | after) & ~ignore
    return float((before & after).sum() / union.sum()) if union.any() else None


def significant_change(
    image: np.ndarray, reference: np.ndarray, threshold: float, open_radius: int = 0
) -> Mask:
    """Pixels whose colour differs from ``reference`` by more than ``threshold`` (Euclidean
    distance in RGB, 0–441), optionally opened with a disc of ``open_radius`` pixels to
    remove specks (§II.C, Fig. 7a). At 160x120 a small object is only a few pixels across,
    so the default leaves shapes alone and callers drop specks by component area instead."""
    difference = np.linalg.norm(image[..., :3].astype(np.float32) - reference[..., :3], axis=-1)
    changed = (difference > threshold).astype(np.uint8)
    if open_radius > 0:
        size = 2 * open_radius + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        changed = cv2.morphologyEx(changed, cv2.MORPH_OPEN, kernel)
    return changed.astype(bool)


def connected_components(mask: Mask, min_area: int = 1) -> list[Mask]:
    """The 8-connected components of ``mask`` with at least ``min_area`` pixels, largest first."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        mask.astype(np.uint8), connectivity=8
    )
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= min_area]
    return [labels == i for i in order]


def foreground_objects(
    image: np.ndarray,
    reference: np.ndarray,
    threshold: float,
    min_area: int,
    max_objects: int | None = None,
) -> list[Mask]:
    """Foreground objects O_k: connected components of significantly changed pixels between
    the current image and the image stored at the same node (§II.C), largest first."""
    components = connected_components(significant_change(image, reference, threshold), min_area)
    return components[:max_objects] if max_objects is not None else components


def match_objects(previous: list[Mask], current: list[Mask]) -> dict[int, int]:
    """Individuates objects over time: index in ``previous`` -> index in ``current``, by the
    assignment that maximises total IOU; pairs that do not overlap at all stay unmatched."""
    if not previous or not current:
        return {}
    score = np.array([[iou(p, c) or 0.0 for c in current] for p in previous])
    rows, cols = linear_sum_assignment(-score)
    return {int(r): int(c) for r, c in zip(rows, cols, strict=True) if score[r, c] > 0.0}


def convex_hull(mask: Mask) -> Mask:
    """The filled convex hull of a mask's pixels (empty for an empty mask)."""
    points = cv2.findNonZero(mask.astype(np.uint8))
    hull = np.zeros(mask.shape, np.uint8)
    if points is not None:
        cv2.fillConvexPoly(hull, cv2.convexHull(points), 1)
    return hull.astype(bool) | mask


def swept_hull(g_i: Mask, g_j: Mask) -> Mask:
    """Convex-hull approximation of the swept gripper region G(e_ij, c) from the endpoint
    gripper masks G(n_i, c) and G(n_j, c) (§I.C, after eq. 1)."""
    return convex_hull(g_i | g_j)


def swept_union(frames: list[Mask]) -> Mask:
    """G(e_ij, c) from a video: every pixel that showed the gripper in some frame (eq. 1)."""
    return np.logical_or.reduce(frames)


def colour_mask(image: np.ndarray, lower_hsv, upper_hsv) -> Mask:
    """Pixels whose OpenCV HSV colour (H 0–179, S and V 0–255) lies in [lower, upper]."""
    hsv = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2HSV)
    return cv2.inRange(hsv, np.asarray(lower_hsv), np.asarray(upper_hsv)).astype(bool)


MIN_BRIGHTNESS = 60  # R + G + B below which a pixel's chromaticity is noise


def chromaticity(image: np.ndarray) -> np.ndarray:
    """(r, g, b) / (r + g + b) per pixel, float (H, W, 3): colour without its shading, so that
    a face of an object in light and one in shadow share it."""
    rgb = np.asarray(image[..., :3], dtype=np.float32)
    return rgb / np.maximum(rgb.sum(axis=-1, keepdims=True), 1.0)


def _bright(image: np.ndarray) -> Mask:
    """Pixels bright enough for their chromaticity to mean something."""
    return np.asarray(image[..., :3], dtype=np.int32).sum(axis=-1) >= MIN_BRIGHTNESS


def colour_of(image: np.ndarray, mask: Mask) -> np.ndarray | None:
    """The median chromaticity (3,) of ``mask``'s bright pixels; None when it has none."""
    bright = mask & _bright(image)
    if not bright.any():
        return None
    return np.median(chromaticity(image)[bright], axis=0)


def colour_distance(image: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """Per pixel (H, W), how far its chromaticity lies from ``colour``; inf where the pixel
    is too dark for its chromaticity to mean anything."""
    distance = np.linalg.norm(chromaticity(image) - np.asarray(colour, np.float32), axis=-1)
    return np.where(_bright(image), distance, np.inf)


def colour_like(image: np.ndarray, colour: np.ndarray, tolerance: float) -> Mask:
    """Bright pixels whose chromaticity lies within ``tolerance`` of ``colour``."""
    return colour_distance(image, colour) < tolerance


ARM_EDGE_PX = 2  # pixels about the arm's stored mask where its edge flickers with noise


def near(mask: Mask, px: int) -> Mask:
    """``mask`` grown by ``px`` pixels (a square neighbourhood)."""
    size = 2 * px + 1
    return cv2.dilate(mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)


def erode(mask: Mask, px: int) -> Mask:
    """``mask`` shrunk by ``px`` pixels (a square neighbourhood)."""
    size = 2 * px + 1
    return cv2.erode(mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)


def clear_of(mask: Mask, robot: Mask, px: int = ARM_EDGE_PX) -> Mask:
    """``mask`` without the pixels within ``px`` of the ``robot`` mask (the arm as stored
    at the node the agent looks from)."""
    return mask & ~near(robot, px)


def valid_depth(depth: np.ndarray) -> Mask:
    """Pixels where the depth camera returned a range."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    return np.isfinite(d) & (d > 0)


DEPTH_EDGE = 0.03  # m: a depth jump within a 3x3 neighbourhood that marks a silhouette edge


def without_depth_edges(depth: np.ndarray, jump: float = DEPTH_EDGE) -> np.ndarray:
    """Depth (float32 m, (H, W) or (N, H, W)) with NaN, no return, where the camera returned
    nothing and on the far side of silhouette edges: where a pixel lies more than ``jump``
    behind the nearest valid depth of its 3x3 neighbourhood. A colour segment's border
    pixels blend its colour with what lies behind it while their depth is the background's,
    so a range D(I, M) or a mean depth read there would reach behind the object (grasp paper
    §II.A); the object's own border pixels keep their depth."""
    d = depth[..., 0] if depth.ndim == 3 and depth.shape[-1] == 1 else depth
    d = np.asarray(d, dtype=np.float32)
    valid = np.isfinite(d) & (d > 0)
    size = (1, 3, 3) if d.ndim == 3 else (3, 3)
    nearest = ndimage.minimum_filter(np.where(valid, d, np.inf), size=size, mode="nearest")
    with np.errstate(invalid="ignore"):
        near = d - nearest <= jump
    return np.where(valid & near, d, np.nan).astype(np.float32)


def depth_range(depth: np.ndarray, mask: Mask) -> tuple[float, float] | None:
    """D(I, M): the range [min, max] of valid depths (m) within ``mask`` (grasp paper §II.A);
    None when the mask holds no valid depth."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    values = d[mask & valid_depth(d)]
    if values.size == 0:
        return None
    return float(values.min()), float(values.max())


def hand_centre(gripper: Mask, depth: np.ndarray) -> tuple[float, float, float] | None:
    """c = (u, v, d): the gripper segment's centre of mass in pixels and its mean valid depth
    in metres (grasp paper §II.A); None for an empty segment or one with no valid depth."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    vs, us = np.nonzero(gripper)
    values = d[gripper & valid_depth(d)]
    if us.size == 0 or values.size == 0:
        return None
    return float(us.mean()), float(vs.mean()), float(values.mean())


def background_depth(depths: np.ndarray) -> np.ndarray:
    """The depth of what lies behind the robot: the farthest depth each pixel returned over
    many views of the object-free workcell at different arm configurations (the arm is
    always in front of the table and the room); ``inf`` where no view returned a range."""
    d = np.where(np.isfinite(depths) & (depths > 0), depths, -np.inf).max(axis=0)
    return np.where(np.isfinite(d), d, np.inf).astype(np.float32)


SURFACE_BELOW = 2  # rows under the gripper's lowest pixel where the surface beneath is read
SURFACE_MARGIN = 0.02  # m in front of the background that marks the robot, not the surface


def surface_gap(
    gripper: Mask, depth: np.ndarray, background: np.ndarray, below: int = SURFACE_BELOW
) -> float:
    """How far (m of depth) the hand is seen in front of the surface beneath it: over the
    gripper segment's image columns, the median step from the depth of its lowest pixel to
    the depth ``below`` rows under it, where that pixel shows the background (table or room,
    not the robot). A hand resting on the table meets it with a small step; one held high
    above it stands in front of surfaces far behind. ``inf`` where no column shows both."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    columns = np.flatnonzero(gripper.any(axis=0))
    if columns.size == 0:
        return float("inf")
    lowest = gripper.shape[0] - 1 - np.argmax(gripper[::-1, columns], axis=0)
    under = lowest + below
    inside = under < gripper.shape[0]
    columns, lowest, under = columns[inside], lowest[inside], under[inside]
    hand, surface = d[lowest, columns], d[under, columns]
    shows_background = surface >= background[under, columns] - SURFACE_MARGIN
    usable = shows_background & np.isfinite(hand) & np.isfinite(surface) & (hand > 0)
    usable &= ~gripper[under, columns]
    if not usable.any():
        return float("inf")
    return float(np.median(surface[usable] - hand[usable]))


# The gripper's marker colour (magenta, pps_drake/data/baxter: MARKER_RGBA) in OpenCV HSV.
MARKER_HSV_LOW = (140, 120, 60)
MARKER_HSV_HIGH = (165, 255, 255)


def gripper_segment(image: np.ndarray) -> Mask:
    """G(I): the gripper segment, found by its marker colour (the reach paper's "simple image
    processing techniques", §I.C). ``benchmarks/bench_gripper_segmentation.py`` measures its
    agreement with the renderer's label image."""
    return colour_mask(image, MARKER_HSV_LOW, MARKER_HSV_HIGH)


def background_image(images: np.ndarray) -> np.ndarray:
    """The static background: per-pixel median over images taken at many arm poses (the
    arm moves, the neutral background does not)."""
    return np.median(images[..., :3], axis=0).astype(np.uint8)


ROBOT_THRESHOLD = 40.0  # colour distance from the background that marks the robot


def robot_segments(images: np.ndarray, threshold: float = ROBOT_THRESHOLD) -> np.ndarray:
    """R(I) for a stack of images (N, H, W, 3) of one camera with no foreground objects:
    pixels that differ significantly from the median background."""
    background = background_image(images)
    return np.stack([significant_change(image, background, threshold) for image in images])


def without_gripper(robot: np.ndarray, gripper: np.ndarray) -> np.ndarray:
    """The rest of the robot, R(I) minus G(I): the arm (any stack of masks)."""
    return robot & ~gripper


def arm_segment(image: np.ndarray, background: np.ndarray, gripper: Mask) -> Mask:
    """The robot without its gripper, R(I) minus G(I), in an image with no foreground
    objects, against the camera's median ``background`` (``background_image``)."""
    return without_gripper(significant_change(image, background, ROBOT_THRESHOLD), gripper)


def finger_direction(gripper: Mask, robot: Mask) -> np.ndarray | None:
    """Image-space direction (unit (du, dv)) parallel to the gripper fingers, pointing from
    the wrist towards the fingertips (grasp paper §II.B, v_p and v_f).

    The axis is the principal axis of the gripper segment G; its sense is away from where G
    meets the rest of the robot segment R (the wrist). None when G has fewer than 3 pixels
    or does not touch the rest of R.
    """
    vs, us = np.nonzero(gripper)
    if us.size < 3:
        return None
    points = np.column_stack([us, vs]).astype(float)
    centre = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
    axis = axes[0]
    ring = cv2.dilate(gripper.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    wv, wu = np.nonzero(ring & robot & ~gripper)
    if wu.size == 0:
        return None
    wrist = np.array([wu.mean(), wv.mean()])
    if np.dot(centre - wrist, axis) < 0:
        axis = -axis
    return axis / np.linalg.norm(axis)


def finger_vector(gripper: Mask, robot: Mask, depth: np.ndarray) -> np.ndarray | None:
    """The fingers' direction from wrist to tips in (u, v, d) space (grasp paper §II.B, v_p
    and v_f): (pixels, pixels, metres), not normalised.

    The image axis and its sense are ``finger_direction``'s; the gripper's pixels are split
    at their centre across that axis, and the vector runs from the centroid of the wrist half
    to that of the tip half, each with the mean valid depth of its pixels. None where the
    direction is unknown or a half has no valid depth."""
    axis = finger_direction(gripper, robot)
    return None if axis is None else _halves_vector(gripper, axis, depth)


def _sides_vector(
    points: np.ndarray, vs: np.ndarray, us: np.ndarray, d: np.ndarray, side: np.ndarray
) -> np.ndarray | None:
    """From the (u, v, d) centre of the ``~side`` pixels to that of the ``side`` ones, each
    with the mean valid depth of its pixels; None when a side has no valid depth."""
    valid = valid_depth(d)[vs, us]
    ends = []
    for part in (~side, side):
        if not np.any(part & valid):
            return None
        ends.append(np.r_[points[part].mean(axis=0), d[vs[part & valid], us[part & valid]].mean()])
    return ends[1] - ends[0]


def _halves_vector(gripper: Mask, axis: np.ndarray, depth: np.ndarray) -> np.ndarray | None:
    """From the wrist half's (u, v, d) centre to the tip half's, the gripper split at its
    centre across the unit image ``axis`` pointing to the tips (``finger_vector``)."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    vs, us = np.nonzero(gripper)
    points = np.column_stack([us, vs]).astype(float)
    return _sides_vector(points, vs, us, d, (points - points.mean(axis=0)) @ axis >= 0)


def seen_finger_vector(gripper: Mask, depth: np.ndarray, sense: np.ndarray) -> np.ndarray | None:
    """``finger_vector`` of a hand seen away from the graph's nodes, where the rest of the
    robot is not segmented: the principal axis of G, its sense the one nearer ``sense``
    (the finger direction the agent stored at its nearest node). None for fewer than 3
    pixels, an unknown sense or a half with no valid depth."""
    vs, us = np.nonzero(gripper)
    sense = np.asarray(sense, dtype=np.float64)[:2]
    if us.size < 3 or not np.all(np.isfinite(sense)) or not np.any(sense):
        return None
    points = np.column_stack([us, vs]).astype(float)
    axis = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)[2][0]
    return _halves_vector(gripper, axis if axis @ sense >= 0 else -axis, depth)


def opening_vector(gripper: Mask, depth: np.ndarray, finger: np.ndarray) -> np.ndarray | None:
    """The line between the two fingers as the camera sees them, in (u, v, d) space: from
    the centre of the tip half's pixels on one side of the fingers' image axis to the centre
    of those on the other side, each with its mean valid depth (for the ``wrist`` method,
    ours: the grasp paper's third condition, §V.A). ``finger`` is the hand's finger vector
    (``finger_vector``), whose image part gives the axis and the tip half. Where the fingers
    overlap in the image the vector is short: its length is the look's weight. None when a
    side has no valid depth."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    axis = np.asarray(finger, dtype=np.float64)[:2]
    if not np.all(np.isfinite(axis)) or not np.any(axis):
        return None
    axis /= np.linalg.norm(axis)
    vs, us = np.nonzero(gripper)
    points = np.column_stack([us, vs]).astype(float)
    tips = (points - points.mean(axis=0)) @ axis >= 0
    points, vs, us = points[tips], vs[tips], us[tips]
    if len(points) < 2:
        return None
    across = (points - points.mean(axis=0)) @ np.array([-axis[1], axis[0]])
    return _sides_vector(points, vs, us, d, across >= 0)


def surface_fit(
    mask: Mask, depth: np.ndarray, inner: int = 6, outer: int = 24
) -> np.ndarray | None:
    """The surface an object stands on, as its depth is seen round the object's ``mask``:
    (a, b, c) with 1/d = a u + b v + c (a plane seen through a pinhole), fitted over a ring
    of pixels ``inner`` to ``outer`` from the mask and refitted without outliers. None with
    fewer than 30 valid pixels in the ring."""
    m = mask.astype(np.uint8)
    ring = cv2.dilate(m, np.ones((2 * outer + 1,) * 2, np.uint8)) > 0
    ring &= ~(cv2.dilate(m, np.ones((2 * inner + 1,) * 2, np.uint8)) > 0)
    ring &= valid_depth(depth)
    vs, us = np.nonzero(ring)
    if len(us) < 30:
        return None
    A = np.column_stack([us, vs, np.ones(len(us))]).astype(np.float64)
    inverse = 1.0 / depth[vs, us].astype(np.float64)
    keep = np.ones(len(us), bool)
    for _ in range(4):
        coef = np.linalg.lstsq(A[keep], inverse[keep], rcond=None)[0]
        residual = np.abs(A @ coef - inverse)
        keep = residual <= 3.0 * max(float(np.median(residual[keep])), 1e-9)
        if keep.sum() < 30:
            return None
    return coef


def top_centre(mask: Mask, depth: np.ndarray, coef: np.ndarray, share: float = 0.8):
    """The centre (u, v, d) of an object's top: of its pixels with valid depth, those
    standing at least ``share`` of the highest one's rise above the surface ``coef``
    (``surface_fit``: the surface's depth along the pixel's ray less the object's). None
    without a pixel above the surface."""
    vs, us = np.nonzero(mask & valid_depth(depth))
    if not len(us):
        return None
    d = depth[vs, us].astype(np.float64)
    rise = 1.0 / (np.column_stack([us, vs, np.ones(len(us))]) @ coef) - d
    if not rise.max() > 0:
        return None
    top = rise >= share * rise.max()
    return np.array([us[top].mean(), vs[top].mean(), d[top].mean()])

"""The agent's view of foreground objects (reach paper §II.C, Fig. 7a).

At node n the agent compares each camera's current image with the image P(n, c) stored when
the graph was built, segments the significantly changed pixels into connected components,
and keeps track of which component is which object k from look to look.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from pps_drake.perception.masks import (
    colour_distance,
    colour_of,
    foreground_objects,
    match_objects,
    tolerant_iou,
)

CHANGE_THRESHOLD = 40.0  # RGB distance (0-441) that counts as a significant change
MIN_OBJECT_AREA = 10  # pixels; smaller components are noise or arm-edge flicker

# Objects whose colours (median chromaticities) lie this far apart have their pixels told
# apart by colour where one component holds both (one pushed against the other): a pixel
# within COLOUR_MATCH of an object's colour, and at most half as far from it as from any
# other's, is that object's; one of neither colour (the arm's grey edge, a shadow) goes by
# nearness to their silhouettes.
COLOUR_APART = 0.2
COLOUR_MATCH = 0.25

ObjectViews = dict[str, np.ndarray]  # camera -> silhouette O_k(n, c) (empty if unseen)
ObjectColours = dict[str, np.ndarray]  # camera -> the object's chromaticity there (3,)


def segment(image: np.ndarray, stored: np.ndarray, max_objects: int | None) -> list[np.ndarray]:
    """The foreground components of one camera's image, largest first (at most
    ``max_objects`` of them, all when None)."""
    return foreground_objects(image, stored, CHANGE_THRESHOLD, MIN_OBJECT_AREA, max_objects)


def track(
    previous: list[ObjectViews],
    found: Mapping[str, list[np.ndarray]],
    shape: tuple[int, int],
    appear: bool = True,
    images: Mapping[str, np.ndarray] | None = None,
    colours: list[ObjectColours] | None = None,
) -> list[ObjectViews]:
    """Assigns this look's components to the objects seen before, camera by camera: by the
    IOU-maximising matching with their last silhouettes, then the components left over,
    largest first, to the objects that overlap none: those new to this camera (no entry in
    ``previous``), those lost (they moved), and, when ``appear``, those unseen there so
    far. An object with no component in a camera is unseen there (an empty silhouette).

    A component is first split (``split_merged``; by the objects' ``colours`` where they
    differ, in this look's ``images``) where it lies over the silhouettes of
    several objects, or of one while another is lost (one fell against the other), and
    cut where it reaches beyond the silhouettes it overlaps while a new object is looked
    for (``beyond_known``): the reach-avoid trials show the target alone first, so an
    obstacle placed against it must not be taken for part of it (§II.I)."""
    result: list[ObjectViews] = [dict() for _ in previous]
    for camera, components in found.items():
        new = [k for k, views in enumerate(previous) if camera not in views]
        before = [views.get(camera, np.zeros(shape, bool)) for views in previous]
        overlapped = [any(np.any(m & c) for c in components) for m in before]
        lost = [k for k, m in enumerate(before) if m.any() and not overlapped[k]]
        if new:
            components = [part for c in components for part in beyond_known(c, before)]
        image = images.get(camera) if images is not None else None
        tints = [known.get(camera) for known in colours] if colours else None
        components = [
            part for c in components for part in split_merged(c, before, lost, image, tints)
        ]
        matched = match_objects(before, components)
        leftovers = [c for c in range(len(components)) if c not in matched.values()]
        for k in range(len(previous)):
            may_take = k in new or k in lost or (appear and not before[k].any())
            if k not in matched and leftovers and may_take:
                matched[k] = leftovers.pop(0)  # components come largest first
            result[k][camera] = components[matched[k]] if k in matched else np.zeros(shape, bool)
    return result


def beyond_known(component: np.ndarray, before: list[np.ndarray]) -> list[np.ndarray]:
    """A component cut in two where it reaches more than a pixel beyond the last
    silhouettes it overlaps, the part beyond kept when it is large enough to be an object
    (MIN_OBJECT_AREA); itself when it overlaps none or does not reach beyond them."""
    known = np.logical_or.reduce([m for m in before if np.any(m & component)] or [component])
    near = component & cv2.dilate(known.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    rest = component & ~near
    if np.count_nonzero(rest) < MIN_OBJECT_AREA:
        return [component]
    return sorted([near, rest], key=np.count_nonzero, reverse=True)


def split_merged(
    component: np.ndarray,
    before: list[np.ndarray],
    lost: list[int],
    image: np.ndarray | None = None,
    colours: list[np.ndarray | None] | None = None,
) -> list[np.ndarray]:
    """One component as it lies over the objects' last silhouettes ``before``: itself
    when it overlaps the silhouettes of fewer than two objects counting the ``lost`` ones
    (seen before, overlapping no component now), else one part per such object, each pixel
    going to the object whose last silhouette is nearest (ties to the earlier one). An
    object that stayed put keeps its own silhouette, and one that moved against it gets
    the rest, instead of one of the two losing its identity in this camera.

    Where the ``image`` and every such object's colour are known and those colours lie
    COLOUR_APART or more apart, a pixel of one object's colour (within COLOUR_MATCH, and
    half as far from it as from any other's) goes instead to that object, and a pixel of
    neither colour (a shaded edge, the arm's grey) to the object whose pixels of its colour
    lie nearest: a target pushed against an obstacle that stayed put keeps its own pixels
    even where they lie nearer the obstacle's silhouette."""
    owners = [k for k, m in enumerate(before) if np.any(m & component)]
    owners = sorted(set(owners) | set(lost)) if owners else []
    if len(owners) < 2:
        return [component]
    seeds = [before[k] for k in owners]
    tints = [colours[k] if colours and k < len(colours) else None for k in owners]
    matched = None
    if image is not None and all(t is not None for t in tints) and _apart(tints):
        by_colour = np.stack([colour_distance(image, t) for t in tints])
        first, second = np.sort(by_colour, axis=0)[:2]
        matched = component & (first < COLOUR_MATCH) & (first <= 0.5 * second)
        owner = np.argmin(by_colour, axis=0)
        # The rest go by nearness to what this look's colours gave each object (to its
        # last silhouette where they gave it nothing): a target's shaded edge goes with it.
        seeds = [
            own if (own := matched & (owner == n)).any() else seed for n, seed in enumerate(seeds)
        ]
    distances = np.stack(
        [cv2.distanceTransform((~seed).astype(np.uint8), cv2.DIST_L2, 5) for seed in seeds]
    )
    nearest = np.argmin(distances, axis=0)
    if matched is not None:
        nearest = np.where(matched, owner, nearest)
    parts = [component & (nearest == k) for k in range(len(owners))]
    return sorted((p for p in parts if p.any()), key=np.count_nonzero, reverse=True)


def _apart(colours: list[np.ndarray]) -> bool:
    return all(
        np.linalg.norm(a - b) >= COLOUR_APART
        for i, a in enumerate(colours)
        for b in colours[i + 1 :]
    )


def colours_of(
    views: list[ObjectViews], images: Mapping[str, np.ndarray], before: list[ObjectColours]
) -> list[ObjectColours]:
    """Each object's colour in each camera (``colour_of``) as the first look that saw it
    there found it (``before``: the colours known so far). An object's colour does not
    change; kept from its first sight, it cannot drift after a silhouette assigned wrongly
    at a later look."""
    out = []
    for k, v in enumerate(views):
        colours = dict(before[k]) if k < len(before) else {}
        for c, mask in v.items():
            if c not in colours and mask.any():
                colour = colour_of(images[c], mask)
                if colour is not None:
                    colours[c] = colour
        out.append(colours)
    return out


def first_views(found: Mapping[str, list[np.ndarray]], count: int, shape) -> list[ObjectViews]:
    """Objects at their first look: the ``count`` largest components in each camera."""
    views = [dict() for _ in range(count)]
    for camera, components in found.items():
        for k in range(count):
            views[k][camera] = components[k] if k < len(components) else np.zeros(shape, bool)
    return views


def persistence_ious(
    before: ObjectViews, after: ObjectViews, covered: ObjectViews | None = None
) -> dict[str, float | None]:
    """IOU(O_k(n_i, c), O''_k(n_i, c)) per camera (eqs. 6–7; ``tolerant_iou``: the
    disagreements along the first silhouette's edge are image noise), over the pixels that
    ``covered`` (per camera: what else was seen there at either look, the other objects)
    leaves free: an object another one now stands in front of has not moved by that. None
    in a camera where fewer than MIN_OBJECT_AREA of its pixels are left to judge by."""
    ious = {}
    for c, mask in before.items():
        now = after.get(c, np.zeros_like(mask))
        if covered is not None and c in covered:
            free = ~covered[c]
            if (mask & free).sum() < MIN_OBJECT_AREA and mask.sum() >= MIN_OBJECT_AREA:
                ious[c] = None
                continue
            mask, now = mask & free, now & free
        ious[c] = tolerant_iou(mask, now)
    return ious


def third_move_ious(
    judged: ObjectViews, after: ObjectViews, covered: ObjectViews, arm_after: ObjectViews
) -> dict[str, float | None]:
    """IOU(O''_k(n_i, c), O'''_k(n_j, c)): the object as the edge's judgement left it at
    n_i and as the look after the third move (forward to n_j again) finds it, over the
    pixels ``covered`` leaves free (the arm's at both nodes, the other objects). The two
    looks see the arm in different places, so a camera is judged only where the object
    showed MIN_OBJECT_AREA free pixels at O'' (None elsewhere): one the arm hid at n_i and
    shows at n_j has not moved by that. Nor is it judged where it touches ``arm_after`` (the
    arm at n_j and a margin): where the arm stands against an object, their blended edge
    changes by more than the arm's stored segment holds."""
    ious = persistence_ious(judged, after, covered)  # None where too little is left free
    for c, mask in judged.items():
        touching = c in arm_after and np.any(mask & arm_after[c])
        if np.count_nonzero(mask) < MIN_OBJECT_AREA or touching:
            ious[c] = None
    return ious


def others(views: list[ObjectViews], k: int, also: list[ObjectViews] = ()) -> ObjectViews:
    """Per camera, the union of every object's masks but the k-th, in ``views`` and
    ``also`` (the same objects at another look)."""
    out: ObjectViews = {}
    for group in (views, also):
        for j, v in enumerate(group):
            if j == k:
                continue
            for c, mask in v.items():
                out[c] = out[c] | mask if c in out else mask.copy()
    return out

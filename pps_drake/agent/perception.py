"""The agent's view of foreground objects (reach paper §II.C, Fig. 7a), and of a grasp
trial's target (grasp paper §V).

At node n the agent compares each camera's current image with the image P(n, c) stored when
the graph was built, segments the significantly changed pixels into connected components,
and keeps track of which component is which object k from look to look. In a grasp trial it
re-finds the target by its colour (``refind_target``, ``target_moved``) and judges after
the retreat whether the object followed the hand (``in_hand``, ``followed_hand``).
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from pps_drake.perception.masks import (
    colour_distance,
    colour_like,
    colour_of,
    connected_components,
    foreground_objects,
    gripper_segment,
    match_objects,
    near,
    significant_change,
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

# Seeing the target of a grasp trial again (``closed-loop``, chosen on development seeds: it
# is re-found at every look by its colour) and whether it followed the hand.
TARGET_COLOUR_TOLERANCE = 0.08  # chromaticity distance from the target's colour at the first look
TARGET_SEARCH_PX = 6  # the target is sought this near its last mask
TARGET_LEFT = 0.5  # share of its last mask's unoccluded pixels that left: it has moved
MIN_SEEN = 5  # pixels of the target's last mask the gripper leaves uncovered, to judge a move
HAND_TOUCH_PX = 3  # an object this near the gripper's mask touches the hand (followed_hand)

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


def refind_target(
    rgb: np.ndarray,
    colour: np.ndarray,
    last: np.ndarray,
    hand: np.ndarray,
    tolerance: float = TARGET_COLOUR_TOLERANCE,
    search: int = TARGET_SEARCH_PX,
) -> np.ndarray:
    """The target's mask now (``closed-loop``): the pixels of its colour at the first look
    (chromaticity, ``perception.masks.colour_like``), not the gripper's, in the connected
    components that come within ``search`` pixels of its ``last`` mask. Empty when none
    does (the target hidden or gone)."""
    around = near(last, search)
    like = colour_like(rgb, colour, tolerance) & ~hand
    out = np.zeros(last.shape, bool)
    for part in connected_components(like, 1):
        if np.any(part & around):
            out |= part
    return out


def target_moved(
    last: np.ndarray, now: np.ndarray, hand: np.ndarray, share: float = TARGET_LEFT
) -> bool | None:
    """Whether the target has left its ``last`` mask: ``share`` or more of that mask's
    pixels the gripper does not now cover are no longer the target's. None when the
    gripper covers nearly all of it (fewer than MIN_SEEN pixels to judge by)."""
    seen = last & ~near(hand, 1)
    if seen.sum() < MIN_SEEN:
        return None
    return bool((seen & ~now).sum() >= share * seen.sum())


def object_after_move(
    image: np.ndarray, stored: np.ndarray, stored_gripper: np.ndarray, threshold: float
) -> np.ndarray:
    """The foreground at a node after a move, without the gripper: pixels changed from the
    node's stored image, less the gripper as it is seen now and as it was stored there
    (closed fingers change pixels that are not the object's)."""
    difference = np.linalg.norm(image.astype(np.float32) - stored.astype(np.float32), axis=-1)
    return (difference > threshold) & ~near(gripper_segment(image) | stored_gripper, 1)


def in_hand(
    rgb: np.ndarray,
    stored: np.ndarray,
    stored_gripper: np.ndarray,
    colour: np.ndarray,
    place: np.ndarray,
    threshold: float,
    reach: int = HAND_TOUCH_PX,
) -> bool | None:
    """Perceived grasp by the target's colour (§V): after the retreat, has the target left
    ``place`` (its pixels of its colour before the final move) and do pixels of its colour
    that the node's ``stored`` image lacks lie against the gripper, within ``reach``
    pixels? Of its place only what neither the gripper seen now nor the gripper stored at
    the node covers is judged: it has left when fewer than half of those pixels are still
    its colour. Seen this way a block held low in the fingers counts, though the change
    left beside the stored gripper's mask is a sliver (``followed_hand``). None when the
    gripper covers nearly all its place."""
    hand = gripper_segment(rgb)
    open_place = place & ~near(hand | stored_gripper, 1)
    if open_place.sum() < MIN_SEEN:
        return None
    like = colour_like(rgb, colour, TARGET_COLOUR_TOLERANCE)
    if (open_place & like).sum() >= TARGET_LEFT * open_place.sum():
        return False  # it is still where it stood
    beside = like & significant_change(rgb, stored, threshold) & ~hand & near(hand, reach)
    return bool(beside.sum() >= MIN_SEEN)


def followed_hand(
    mask: np.ndarray,
    hand: np.ndarray,
    hand_uv: np.ndarray,
    target_uv: np.ndarray,
    min_shift: float = 3.0,
    reach: int = HAND_TOUCH_PX,
) -> bool | None:
    """Perceived grasp (§III, §V): after the hand moved away from the target, has the
    object's mask left the target's old centre (by ``min_shift`` pixels or more) for the
    hand: touching the gripper's mask as seen now (within ``reach`` pixels) or nearer the
    hand's centre ``hand_uv`` than its old place? A block held in the fingers hangs beside
    them, however far the hand's centre is, or lies towards the hand when the fingers leave
    the image; one knocked away or left in place lies apart from them. None when the object
    is unseen."""
    if not np.any(mask) or not np.all(np.isfinite(target_uv)):
        return None
    vs, us = np.nonzero(mask)
    centre = np.array([us.mean(), vs.mean()])
    if np.linalg.norm(centre - target_uv) < min_shift:
        return False
    if np.any(mask & near(hand, reach)):
        return True
    if not np.all(np.isfinite(hand_uv)):
        return False
    return bool(np.linalg.norm(centre - hand_uv) < np.linalg.norm(centre - target_uv))

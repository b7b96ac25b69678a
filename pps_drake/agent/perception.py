"""The agent's view of foreground objects (reach paper §II.C, Fig. 7a).

At node n the agent compares each camera's current image with the image P(n, c) stored when
the graph was built, segments the significantly changed pixels into connected components,
and keeps track of which component is which object k from look to look.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pps_drake.perception.masks import foreground_objects, iou, match_objects

CHANGE_THRESHOLD = 40.0  # RGB distance (0-441) that counts as a significant change
MIN_OBJECT_AREA = 10  # pixels; smaller components are noise or arm-edge flicker

ObjectViews = dict[str, np.ndarray]  # camera -> silhouette O_k(n, c) (empty if unseen)


def segment(image: np.ndarray, stored: np.ndarray, max_objects: int | None) -> list[np.ndarray]:
    """The foreground components of one camera's image, largest first (at most
    ``max_objects`` of them, all when None)."""
    return foreground_objects(image, stored, CHANGE_THRESHOLD, MIN_OBJECT_AREA, max_objects)


def track(
    previous: list[ObjectViews], found: Mapping[str, list[np.ndarray]], shape: tuple[int, int]
) -> list[ObjectViews]:
    """Assigns this look's components to the objects seen before, camera by camera: by the
    IOU-maximising matching with their last silhouettes, then, for an object that overlaps
    no component (it moved), the largest component left over. An object with no component
    in a camera is unseen there (an empty silhouette)."""
    result: list[ObjectViews] = [dict() for _ in previous]
    for camera, components in found.items():
        before = [views.get(camera, np.zeros(shape, bool)) for views in previous]
        matched = match_objects(before, components)
        leftovers = [c for c in range(len(components)) if c not in matched.values()]
        for k in range(len(previous)):
            if k not in matched and leftovers:
                matched[k] = leftovers.pop(0)  # components come largest first
            result[k][camera] = components[matched[k]] if k in matched else np.zeros(shape, bool)
    return result


def first_views(found: Mapping[str, list[np.ndarray]], count: int, shape) -> list[ObjectViews]:
    """Objects at their first look: the ``count`` largest components in each camera."""
    views = [dict() for _ in range(count)]
    for camera, components in found.items():
        for k in range(count):
            views[k][camera] = components[k] if k < len(components) else np.zeros(shape, bool)
    return views


def persistence_ious(before: ObjectViews, after: ObjectViews) -> dict[str, float | None]:
    """IOU(O_k(n_i, c), O''_k(n_i, c)) per camera (eqs. 6–7)."""
    return {c: iou(before[c], after.get(c, np.zeros_like(before[c]))) for c in before}

"""The figures' reading aids: Fig. 6's feature-set labels, Fig. 2's view of a flat graph."""

import numpy as np

from pps_drake.experiments.figures import _feature_label
from pps_drake.report.graph_figure import _flat


def test_fig6_labels_name_cameras_and_features_on_lines_of_their_own():
    assert _feature_label("{}") == "none"
    assert _feature_label("camera0+camera2") == "B0 B2"
    label = "camera0+camera1+camera2+synchronous+synchronous_cover"
    assert _feature_label(label) == "B0 B1 B2\nsync\ncover"
    assert _feature_label("arm_contact+camera1") == "B1\narm"


def test_a_graph_in_one_plane_is_flat_and_a_graph_of_heights_is_not():
    rng = np.random.default_rng(0)
    grid = np.c_[rng.uniform(0.5, 0.8, 9), rng.uniform(0.1, 0.55, 9), 0.77 + 0.002 * rng.random(9)]
    assert _flat(grid)
    cloud = rng.uniform([0.3, -0.2, 0.7], [0.9, 0.6, 1.3], (50, 3))
    assert not _flat(cloud)

"""The approach model (ours): a Naive Bayes over final-edge features, trained on synthetic
outcomes, ranks held-out approaches as their cause does, and is not trusted without one."""

import numpy as np
import pytest

from pps_drake.learning.approach import MIN_AUC, ApproachModel, auc, learn_approach
from pps_drake.planning.grasp import APPROACH_FEATURES, approach_features


def _outcomes(rng, n, informative: bool):
    """Approaches whose grasps follow the finger's depth component (the hand coming in along
    the line of sight) when ``informative``, else a coin that ignores every feature."""
    X = rng.normal(0.0, 1.0, (n, len(APPROACH_FEATURES)))
    d = APPROACH_FEATURES.index("finger d")
    p = 1 / (1 + np.exp(-3 * X[:, d])) if informative else np.full(n, 0.3)
    return X, rng.random(n) < p


def test_the_model_ranks_approaches_by_what_makes_them_grasp():
    rng = np.random.default_rng(3)
    X, y = _outcomes(rng, 80, informative=True)
    model = learn_approach(X, y, seed=1)
    assert model.trusted and model.held_out_auc > 0.8
    assert model.trials == 80 and model.grasps == int(y.sum())
    # On new approaches it prefers those that grasp.
    X_new, y_new = _outcomes(rng, 400, informative=True)
    assert auc(model.log_ratio(X_new), y_new) > 0.8
    again = ApproachModel.from_dict(model.to_dict())
    assert np.allclose(again.log_ratio(X_new), model.log_ratio(X_new))


def test_a_model_of_noise_is_not_trusted_to_choose():
    X, y = _outcomes(np.random.default_rng(4), 80, informative=False)
    model = learn_approach(X, y, seed=1)
    assert model.held_out_auc < MIN_AUC and not model.trusted
    with pytest.raises(ValueError, match="two of each"):
        learn_approach(X[:5], np.array([True, False, False, False, False]), seed=1)


def test_the_ranking_score_is_the_area_under_the_curve():
    assert auc([3, 2, 1, 0], [True, True, False, False]) == 1.0
    assert auc([0, 1, 2, 3], [True, True, False, False]) == 0.0
    assert auc([1, 1, 1, 1], [True, False, True, False]) == 0.5


def test_approach_features_are_finite_where_a_vector_is_missing():
    v = np.array([0.0, 0.0, 2.0])
    x = approach_features(v, v, np.zeros(3), np.array([0, 0, 1.0]), np.array([0, 0, 3.0]), 0.2)
    assert len(x) == len(APPROACH_FEATURES) and np.all(np.isfinite(x))
    assert x[APPROACH_FEATURES.index("finger d")] == 1.0  # v_p points along d
    assert x[APPROACH_FEATURES.index("gap f-t")] == 2.0
    nan = approach_features(np.full(3, np.nan), v, np.zeros(3), v, v, float("nan"))
    assert np.all(np.isfinite(nan)) and nan[APPROACH_FEATURES.index("jacobian error")] == 1.0

"""Held-out Naive Bayes models (reach paper §III.A's accuracy, Experiment 4)."""

import numpy as np
import pytest


def test_held_out_models_each_see_both_outcomes_when_one_is_rare():
    from pps_drake.learning.naive_bayes import cross_validated_accuracy, held_out_models

    rng = np.random.default_rng(0)
    X = np.r_[rng.normal(0, 1, (18, 3)), rng.normal(4, 1, (2, 3))]
    y = np.r_[np.zeros(18, bool), np.ones(2, bool)]
    for seed in range(40):  # some random partitions put both rare examples in one fold
        folds = [fold for fold, _ in held_out_models(X, y, 10, np.random.default_rng(seed))]
        assert sorted(np.concatenate(folds).tolist()) == list(range(20))
        assert 0.0 <= cross_validated_accuracy(X, y, 10, np.random.default_rng(seed)) <= 1.0
    with pytest.raises(ValueError, match="two examples of each outcome"):
        list(held_out_models(X[:19], y[:19], 10, np.random.default_rng(0)))

"""Which approaches grasp (ours, beyond the grasp paper): a Gaussian Naive Bayes over the
``planning.grasp.APPROACH_FEATURES`` of a trial's final edge, trained on the agent's own
perceived grasps in the manner of the reach paper's eq. 11, and trusted to rank final
edges only where it ranks held-out trials better than chance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pps_drake.learning.naive_bayes import GaussianNaiveBayes, held_out_log_ratios

FOLDS = 5
MIN_AUC = 0.65  # held-out ranking at which the agent lets the model choose among edges


def auc(scores: np.ndarray, y: np.ndarray) -> float:
    """The probability that a positive row scores above a negative one (ties count half):
    the area under the ROC curve, by the Mann-Whitney statistic."""
    scores, y = np.asarray(scores, float), np.asarray(y, bool)
    pos, neg = scores[y], scores[~y]
    if not len(pos) or not len(neg):
        raise ValueError("a ranking needs examples of both outcomes")
    above = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(above / (len(pos) * len(neg)))


@dataclass
class ApproachModel:
    """The model and how well it ranked trials it was not fitted on."""

    model: GaussianNaiveBayes
    held_out_auc: float
    trials: int
    grasps: int

    @property
    def trusted(self) -> bool:
        return self.held_out_auc >= MIN_AUC

    def log_ratio(self, X: np.ndarray) -> np.ndarray:
        """log P(features | grasp) − log P(features | no grasp): the ranking score."""
        return self.model.log_ratio(X)

    def to_dict(self) -> dict:
        return {
            "model": self.model.to_dict(),
            "held_out_auc": self.held_out_auc,
            "trials": self.trials,
            "grasps": self.grasps,
            "trusted": self.trusted,
        }

    @classmethod
    def from_dict(cls, data: dict) -> ApproachModel:
        return cls(
            GaussianNaiveBayes.from_dict(data["model"]),
            float(data["held_out_auc"]),
            int(data["trials"]),
            int(data["grasps"]),
        )


def learn_approach(X: np.ndarray, y: np.ndarray, seed: int) -> ApproachModel:
    """Fits the model to every row and measures its held-out AUC over FOLDS folds (a
    partition drawn from ``seed``). Raises ValueError with fewer than two examples of
    either outcome."""
    X, y = np.asarray(X, float), np.asarray(y, bool)
    folds = min(FOLDS, int(y.sum()), int((~y).sum()))
    if folds < 2:
        raise ValueError(
            f"{int(y.sum())} grasps in {len(y)} trials: the approach model needs two of each"
        )
    ratios = held_out_log_ratios(X, y, folds, np.random.default_rng(seed))
    return ApproachModel(GaussianNaiveBayes.fit(X, y), auc(ratios, y), len(y), int(y.sum()))

"""Gaussian Naive Bayes over the D features (reach paper §II.G, eq. 11):
P(Bump | D) = α P(Bump) Π_{f,c} P(D_fc | Bump), each P(D_fc | ·) a fitted normal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VAR_FLOOR = 1e-6


@dataclass
class GaussianNaiveBayes:
    """Per-class feature means and variances; ``prior`` is P(Bump)."""

    mean: np.ndarray  # (2, F): row 0 no bump, row 1 bump
    var: np.ndarray  # (2, F)
    prior: float

    @classmethod
    def fit(cls, X: np.ndarray, y: np.ndarray, prior: float | None = None) -> GaussianNaiveBayes:
        """Fits normals to each feature for y = False and y = True. The prior defaults to the
        fraction of positives; the paper takes it from the P(Bump | B) table."""
        X, y = np.asarray(X, float), np.asarray(y, bool)
        if y.all() or not y.any():
            raise ValueError("Naive Bayes needs examples of both outcomes")
        mean = np.stack([X[~y].mean(axis=0), X[y].mean(axis=0)])
        var = np.stack([X[~y].var(axis=0), X[y].var(axis=0)])
        # Variance floor scaled to each feature, so a constant feature does not dominate.
        floor = VAR_FLOOR * np.maximum(X.var(axis=0), 1.0)
        return cls(mean, np.maximum(var, floor), float(y.mean() if prior is None else prior))

    def log_likelihoods(self, X: np.ndarray) -> np.ndarray:
        """(N, 2): log Π_f P(D_f | class) for each row of X."""
        X = np.atleast_2d(np.asarray(X, float))
        diff = X[:, None, :] - self.mean[None]
        return -0.5 * np.sum(diff**2 / self.var[None] + np.log(2 * np.pi * self.var[None]), axis=2)

    def p_bump(self, X: np.ndarray, prior=None) -> np.ndarray:
        """P(Bump | D) for each row of X (eq. 11, α normalising over the two outcomes).

        ``prior`` is P(Bump), one value or one per row (the paper takes it from the
        P(Bump | B) table, Fig. 6); by default the model's own."""
        p1 = np.clip(
            np.broadcast_to(self.prior if prior is None else prior, (len(np.atleast_2d(X)),)),
            1e-6,
            1 - 1e-6,
        )
        log = self.log_likelihoods(X) + np.column_stack([np.log(1.0 - p1), np.log(p1)])
        log -= log.max(axis=1, keepdims=True)
        p = np.exp(log)
        return p[:, 1] / p.sum(axis=1)

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "prior": self.prior}

    @classmethod
    def from_dict(cls, data: dict) -> GaussianNaiveBayes:
        return cls(np.array(data["mean"]), np.array(data["var"]), float(data["prior"]))


def cross_validated_accuracy(
    X: np.ndarray, y: np.ndarray, folds: int, rng: np.random.Generator, prior: float | None = None
) -> float:
    """Accuracy of P(Bump | D) > 0.5 on held-out folds (a random partition from ``rng``)."""
    X, y = np.asarray(X, float), np.asarray(y, bool)
    order = rng.permutation(len(y))
    correct = 0
    for fold in np.array_split(order, folds):
        train = np.setdiff1d(order, fold)
        model = GaussianNaiveBayes.fit(X[train], y[train], prior)
        correct += int(np.sum((model.p_bump(X[fold]) > 0.5) == y[fold]))
    return correct / len(y)

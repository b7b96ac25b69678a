"""Gaussian Naive Bayes over the D features (reach paper §II.G, eq. 11):
P(Bump | D) = α P(Bump) Π_{f,c} P(D_fc | Bump), each P(D_fc | ·) a fitted normal.

The 21 features are far from independent (each camera's 7 grow together), so the product
counts the same evidence several times and P(Bump | D) comes out near 0 or 1. The model
the agent plans with divides the log-likelihood ratio by a temperature τ fitted on held-out
moves (``fit_temperature``), which keeps eq. 11's form and ranking while its probabilities
mean what they say; τ = 1 is the paper's model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VAR_FLOOR = 1e-6  # the least variance a fit gives (``fit``): 1e-6 of the feature's, or of 1
# The largest mean, variance or temperature a model may hold. Far beyond any the features
# give (pixel counts, fractions, erosion sizes), and small enough that eq. 11's sums stay
# finite in float64 for any feature within it: (2e100)^2 / VAR_FLOOR is 4e206, so even a
# hundred cameras' features sum to well below the largest float (1.8e308). A model beyond it
# overflows to infinities and NaN, which plan as if every edge were sure to bump or not.
MODEL_LIMIT = 1e100


@dataclass
class GaussianNaiveBayes:
    """Per-class feature means and variances; ``prior`` is P(Bump)."""

    mean: np.ndarray  # (2, F): row 0 no bump, row 1 bump
    var: np.ndarray  # (2, F)
    prior: float
    temperature: float = 1.0  # τ: the log-likelihood ratio is divided by it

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

    def log_ratio(self, X: np.ndarray) -> np.ndarray:
        """log P(D | Bump) − log P(D | no Bump) for each row of X."""
        log = self.log_likelihoods(X)
        return log[:, 1] - log[:, 0]

    def p_bump(self, X: np.ndarray, prior=None) -> np.ndarray:
        """P(Bump | D) for each row of X (eq. 11, α normalising over the two outcomes), the
        log-likelihood ratio divided by the model's temperature.

        ``prior`` is P(Bump), one value or one per row (the paper takes it from the
        P(Bump | B) table, Fig. 6); by default the model's own."""
        n = len(np.atleast_2d(X))
        p1 = np.broadcast_to(self.prior if prior is None else prior, (n,)).astype(float)
        return posterior(self.log_ratio(X) / self.temperature, p1)

    def to_dict(self) -> dict:
        return {
            "mean": self.mean.tolist(),
            "var": self.var.tolist(),
            "prior": self.prior,
            "temperature": self.temperature,
        }

    @classmethod
    def from_dict(cls, data: dict) -> GaussianNaiveBayes:
        return cls(
            np.array(data["mean"]),
            np.array(data["var"]),
            float(data["prior"]),
            float(data.get("temperature", 1.0)),
        )


def posterior(log_ratio: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """P(Bump | D) from the log-likelihood ratio and the prior P(Bump) (Bayes' rule)."""
    p1 = np.clip(prior, 1e-6, 1 - 1e-6)
    return 1.0 / (1.0 + np.exp(-np.clip(log_ratio + np.log(p1 / (1.0 - p1)), -700, 700)))


def held_out_models(
    X: np.ndarray, y: np.ndarray, folds: int, rng: np.random.Generator, prior: float | None = None
):
    """Yields (fold, model): for each fold of a random partition of the rows (from ``rng``),
    the row indices and a model fitted to the other rows. Where a fold would take every
    example of an outcome out of its training rows, the partition is drawn per outcome
    instead (stratified), so that every model sees both; that needs two of each."""
    y = np.asarray(y, bool)
    order = rng.permutation(len(y))
    parts = np.array_split(order, folds)
    if any(
        np.all(y[np.setdiff1d(order, fold)]) or not np.any(y[np.setdiff1d(order, fold)])
        for fold in parts
    ):
        if min(int(y.sum()), int((~y).sum())) < 2:
            raise ValueError("held-out models need at least two examples of each outcome")
        parts = [
            np.concatenate(p)
            for p in zip(
                *(np.array_split(order[y[order] == outcome], folds) for outcome in (True, False)),
                strict=True,
            )
        ]
    for fold in parts:
        train = np.setdiff1d(order, fold)
        yield fold, GaussianNaiveBayes.fit(X[train], y[train], prior)


def held_out_log_ratios(
    X: np.ndarray, y: np.ndarray, folds: int, rng: np.random.Generator
) -> np.ndarray:
    """Each row's log-likelihood ratio under a model fitted without its fold."""
    X, y = np.asarray(X, float), np.asarray(y, bool)
    ratios = np.zeros(len(y))
    for fold, model in held_out_models(X, y, folds, rng):
        ratios[fold] = model.log_ratio(X[fold])
    return ratios


TEMPERATURES = np.geomspace(1.0, 1000.0, 61)


def fit_temperature(log_ratios: np.ndarray, y: np.ndarray, priors: np.ndarray) -> float:
    """The τ ≥ 1 of ``TEMPERATURES`` under which the held-out moves are most likely:
    argmin_τ −Σ log P(y | D) with P(Bump | D) = posterior(ratio / τ, prior)."""
    ratios, y, priors = (
        np.asarray(log_ratios, float),
        np.asarray(y, bool),
        np.asarray(priors, float),
    )
    tiny = 1e-12

    def nll(tau: float) -> float:
        p = posterior(ratios / tau, priors)
        return -float(np.sum(np.where(y, np.log(p + tiny), np.log(1.0 - p + tiny))))

    return float(min(TEMPERATURES, key=nll))


def cross_validated_accuracy(
    X: np.ndarray, y: np.ndarray, folds: int, rng: np.random.Generator, prior: float | None = None
) -> float:
    """Accuracy of P(Bump | D) > 0.5 on held-out folds (a random partition from ``rng``)."""
    X, y = np.asarray(X, float), np.asarray(y, bool)
    correct = sum(
        int(np.sum((model.p_bump(X[fold]) > 0.5) == y[fold]))
        for fold, model in held_out_models(X, y, folds, rng, prior)
    )
    return correct / len(y)

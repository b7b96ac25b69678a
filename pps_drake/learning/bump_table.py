"""P(Bump | B): how often moves with each set B of positive intersection features caused a
Bump (reach paper §II.E, Fig. 6: P_0 after babbling, P_1 after reach practice)."""

from __future__ import annotations

from dataclasses import dataclass, field


def succession(bumps: int, moves: int) -> float:
    """Laplace's rule of succession, (bumps + 1) / (moves + 2): the estimate of P(Bump) after
    ``bumps`` in ``moves`` under a uniform prior, never exactly 0 or 1."""
    return (bumps + 1) / (moves + 2)


def key(cameras) -> str:
    """A stable name for a feature set B, e.g. ``"camera0+camera2"``, ``"{}"`` when empty."""
    return "+".join(sorted(cameras)) or "{}"


def features_of(name: str) -> frozenset[str]:
    """The feature set B that ``key`` named ``name``."""
    return frozenset() if name == "{}" else frozenset(name.split("+"))


@dataclass
class BumpTable:
    """Counts of moves and of Bumps per feature set B, keyed by ``key(B)``."""

    moves: dict[str, int] = field(default_factory=dict)
    bumps: dict[str, int] = field(default_factory=dict)

    def record(self, features, bumped: bool) -> None:
        k = key(features)
        self.moves[k] = self.moves.get(k, 0) + 1
        self.bumps[k] = self.bumps.get(k, 0) + int(bumped)

    def p_bump_given_b(self, features) -> float | None:
        """P(Bump | B); None for a B never seen."""
        k = key(features)
        n = self.moves.get(k, 0)
        return self.bumps.get(k, 0) / n if n else None

    def prior(self, features) -> float:
        """The prior P(Bump) of an edge for Naive Bayes (§II.G): P(Bump | B) of its feature
        set by the rule of succession (``succession``), over all recorded moves for a B never
        seen. A set seen a few times without a Bump (0 of 6) keeps a prior the D features
        can raise; with the raw frequency 0, eq. 11 would call its edges safe whatever D."""
        k = key(features)
        if self.moves.get(k, 0):
            return succession(self.bumps.get(k, 0), self.moves[k])
        return succession(sum(self.bumps.values()), sum(self.moves.values()))

    def ranked(self) -> list[tuple[str, float]]:
        """Feature sets seen so far with their P(Bump | B), most reliable first. Reliability
        is the rule-of-succession estimate (bumps + 1) / (moves + 2), so a set seen once
        with a Bump (1/1) does not outrank one with 90 Bumps in 100 moves; ties go to more
        moves, then to the name."""
        rows = [(k, self.bumps.get(k, 0), n) for k, n in self.moves.items() if n]
        rows.sort(key=lambda r: (-succession(r[1], r[2]), -r[2], r[0]))
        return [(k, b / n) for k, b, n in rows]

    def projected(self, dropped) -> BumpTable:
        """The table over feature sets without the features ``dropped``: the counts of every
        set that differs from another only in them, summed. It is what an agent that
        cannot compute those features would have counted over the same moves (a graph
        without moments has no synchronous contact). Itself when nothing is dropped."""
        dropped = frozenset(dropped)
        if not any(features_of(k) & dropped for k in self.moves):
            return self
        out = BumpTable()
        for k, n in self.moves.items():
            b = key(features_of(k) - dropped)
            out.moves[b] = out.moves.get(b, 0) + n
            out.bumps[b] = out.bumps.get(b, 0) + self.bumps.get(k, 0)
        return out

    def to_dict(self) -> dict:
        return {
            "moves": dict(sorted(self.moves.items())),
            "bumps": dict(sorted(self.bumps.items())),
        }

    @classmethod
    def from_dict(cls, data: dict) -> BumpTable:
        return cls(moves=dict(data.get("moves", {})), bumps=dict(data.get("bumps", {})))

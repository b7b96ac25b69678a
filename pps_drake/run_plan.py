"""What a reproduction runs (``reproduce``), and what its report reads back
(``report.reproduction``): the run's scale, and the sampled graphs Experiment 6 runs in."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class Scale:
    """Graph sizes and trial counts of a run; None keeps the paper's (the commands'
    defaults). ``literal``: also build the reach paper's literal graph (uniform sampling,
    hull swept regions) and run Experiment 6 in it beside ours; ``ablation``: and in the
    graphs between the two (``ABLATION``)."""

    name: str
    reach_nodes: int = 1001
    reach_swept: str = "exact"
    babble: int | None = None
    reach: int | None = None
    reach_avoid: int | None = None
    grasp_nodes: int | None = None
    grasp_radius: float | None = None  # rad; fewer nodes lie farther apart
    grasp_reach: int | None = None
    grasp_wrist: int | None = None
    grasp: int | None = None
    literal: bool = True
    ablation: bool = True

    def counts(self) -> dict:
        """What differs from the papers' scale, for the report's head."""
        return {k: v for k, v in self.__dict__.items() if k != "name" and v != getattr(FULL, k)}


FULL = Scale("full")
QUICK = Scale(
    "quick",
    reach_nodes=150,
    reach_swept="hull",
    babble=24,
    reach=12,
    reach_avoid=3,
    grasp_nodes=600,
    grasp_radius=0.75,
    grasp_reach=24,
    grasp_wrist=1,
    grasp=5,
    literal=False,
    ablation=False,
)


# fmt: off
@dataclass(frozen=True)
class Exp6Graph:
    """A sampled graph Experiment 6 runs in: its file, sampling and swept regions, the
    experiment's folder and its copy of the agent in a seed's folder, whether the agent uses
    synchronous contact there, and a title."""

    graph: str
    sampling: str
    swept: str
    out: str
    agent: str
    synchronous: bool = True
    title: str = ""


OURS = Exp6Graph("sampled_hv.h5", "hand-in-view", "exact", "exp6_reach_avoid_sampled",
                 "agent_exp6.json", title="our sampled graph")
LITERAL = Exp6Graph("sampled_literal.h5", "uniform", "hull", "exp6_reach_avoid_literal",
                    "agent_exp6_literal.json",
                    title="the paper's literal graph (uniform, hull swept regions)")


def _ablation(graph, sampling, swept, name, synchronous, title) -> Exp6Graph:
    out = f"exp6_ablation_{name}"
    return Exp6Graph(graph, sampling, swept, out, f"agent_{out}.json", synchronous, title)


# {uniform, hand-in-view} x {hull, exact}, exact ones with and without synchronous contact:
# with OURS and LITERAL, what each of our departures adds (the report's ablation table).
ABLATION = (
    _ablation("sampled_uniform_exact.h5", "uniform", "exact", "uniform_exact", True,
              "uniform, exact swept regions"),
    _ablation("sampled_uniform_exact.h5", "uniform", "exact", "uniform_exact_nosync", False,
              "uniform, exact swept regions, no synchronous contact"),
    _ablation("sampled_hv_hull.h5", "hand-in-view", "hull", "hv_hull", True,
              "hand in view, hull swept regions"),
    _ablation("sampled_hv.h5", "hand-in-view", "exact", "hv_exact_nosync", False,
              "hand in view, exact swept regions, no synchronous contact"),
)


def exp6_graphs(scale: Scale) -> list[Exp6Graph]:
    """The graphs Experiment 6 runs in at ``scale``: ours (at the scale's swept regions),
    the paper's literal one, and the ablation's."""
    ours = dataclasses.replace(OURS, swept=scale.reach_swept)
    return [ours] + [LITERAL] * scale.literal + list(ABLATION) * scale.ablation
# fmt: on

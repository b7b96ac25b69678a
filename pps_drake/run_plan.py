"""What a reproduction runs (``reproduce``), and what its report reads back
(``report.reproduction``): the run's scale, and the sampled graphs Experiment 6 runs in."""

from __future__ import annotations

import dataclasses
import shlex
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
    grasp_place: int | None = None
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
    grasp_place=3,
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


PAPERS = ("reach", "grasp")


class ReproduceError(ValueError):
    """A run folder that cannot be resumed with these settings."""


@dataclass(frozen=True)
class Step:
    """One command of the chain. ``key``: its name, unique in the run (also its output's
    folder or file, relative to the run's folder); ``args``: the ``pps-drake`` arguments, or
    ("copy", source, destination) for a copy of an agent file."""

    key: str
    paper: str
    seed: int
    args: tuple[str, ...]
    title: str = ""

    @property
    def command(self) -> str:
        if self.args[0] == "copy":
            return f"cp {self.args[1]} {self.args[2]}"
        return "pps-drake " + shlex.join(self.args)


# fmt: off
def _trials(count: int | None) -> str:
    return "" if count is None else f" --trials {count}"


def _workers(workers: int | None) -> str:
    return "" if workers is None else f" --workers {workers}"


def _step(key: str, paper: str, seed: int, command: str, title: str = "") -> Step:
    return Step(key, paper, seed, tuple(shlex.split(command)), title)


def reach_steps(
    seed: int, scale: Scale, workers: int | None, scenario: str = "reach"
) -> list[Step]:
    """The reach paper's chain for one seed: the Learning Graph, babbling (Experiments
    2-3), reaching (Experiment 4), reach-avoid in the Learning Graph (Experiment 5), then
    each sampled graph (``exp6_graphs``: ours, hand in view, and at the papers' scale the
    paper's literal one and the ablation's) followed at once by the Experiments 6 run in it,
    so that a run stopped between graphs needs none of them again. Each Experiment 6 starts
    from the agent as Experiment 4 left it. ``scenario``: a built-in name or a YAML file."""
    d, scenario = f"reach/seed{seed}", shlex.quote(scenario)
    build = f"build-graph --scenario {scenario} --seed {seed}"
    agent = f"{d}/agent.json"

    def experiment(name, graph, out, trials, agent_file=agent, parallel=False, extra=""):
        return (
            f"experiment {name} --scenario {scenario} --graph {d}/{graph} --agent {agent_file} "
            f"--seed {seed}{_trials(trials)}{_workers(workers) if parallel else ''}{extra} "
            f"--out {d}/{out}"
        )

    graphs = exp6_graphs(scale)
    steps = [
        _step(f"{d}/learning.h5", "reach", seed,
              f"{build} --kind learning --out {d}/learning.h5", "the Learning Graph"),
        _step(f"{d}/exp2_babble", "reach", seed,
              experiment("babble", "learning.h5", "exp2_babble", scale.babble),
              "Experiments 2-3: babbling"),
        _step(f"{d}/exp4_reach", "reach", seed,
              experiment("reach", "learning.h5", "exp4_reach", scale.reach),
              "Experiment 4: learning to reach"),
    ]
    steps += [_step(f"{d}/{g.agent}", "reach", seed, f"copy {agent} {d}/{g.agent}")
              for g in graphs]
    steps.append(_step(f"{d}/exp5_reach_avoid_learning", "reach", seed,
                       experiment("reach-avoid", "learning.h5", "exp5_reach_avoid_learning",
                                  scale.reach_avoid, parallel=True),
                       "Experiment 5: reach and avoid, Learning Graph"))
    by_file: dict[str, list[Exp6Graph]] = {}
    for g in graphs:
        by_file.setdefault(g.graph, []).append(g)
    for file, runs in by_file.items():  # each graph once, in order, then its runs
        first = runs[0]
        sampling = " --sampling hand-in-view" if first.sampling == "hand-in-view" else ""
        steps.append(_step(f"{d}/{file}", "reach", seed,
                           f"{build} --kind sampled --nodes {scale.reach_nodes} "
                           f"--swept {first.swept}{sampling} --out {d}/{file}",
                           f"the sampled graph: {first.title}"))
        for g in runs:
            extra = "" if g.synchronous else " --without-synchronous"
            steps.append(_step(f"{d}/{g.out}", "reach", seed,
                               experiment("reach-avoid", g.graph, g.out, scale.reach_avoid,
                                          f"{d}/{g.agent}", parallel=True, extra=extra),
                               f"Experiment 6: reach and avoid, {g.title}"))
    return steps


def grasp_steps(
    seed: int, scale: Scale, workers: int | None, scenario: str = "grasp"
) -> list[Step]:
    """The grasp paper's chain for one seed: the graph (the scenario's own settings), reach
    practice with the reflex, Experiment 1 (openness), our wrist practice, Experiment 2
    with every method, and our Experiment 3, carry and place. ``scenario``: a built-in name
    or a YAML file."""
    d, scenario = f"grasp/seed{seed}", shlex.quote(scenario)
    nodes = "" if scale.grasp_nodes is None else f" --nodes {scale.grasp_nodes}"
    nodes += "" if scale.grasp_radius is None else f" --radius {scale.grasp_radius}"

    def experiment(name, out, trials=None):
        return (
            f"experiment {name} --scenario {scenario} --graph {d}/grasp.h5 --agent {d}/agent.json "
            f"--seed {seed}{_trials(trials)}{_workers(workers)} --out {d}/{out}"
        )

    return [
        _step(f"{d}/grasp.h5", "grasp", seed,
              f"build-graph --scenario {scenario} --kind sampled{nodes} --seed {seed} "
              f"--out {d}/grasp.h5", "the grasp graph"),
        _step(f"{d}/practice", "grasp", seed,
              experiment("grasp-reach", "practice", scale.grasp_reach),
              "reach practice with the reflex"),
        _step(f"{d}/exp1", "grasp", seed, experiment("grasp-openness", "exp1"),
              "Experiment 1: the open gripper"),
        _step(f"{d}/wrist", "grasp", seed,
              experiment("grasp-wrist", "wrist", scale.grasp_wrist),
              "the wrist's practice (ours)"),
        _step(f"{d}/exp2", "grasp", seed, experiment("grasp", "exp2", scale.grasp),
              "Experiment 2: choosing the final edge"),
        _step(f"{d}/exp3_place", "grasp", seed,
              experiment("grasp-place", "exp3_place", scale.grasp_place),
              "Experiment 3 (ours): carry and place"),
    ]
# fmt: on


def plan(
    papers: tuple[str, ...], seeds: list[int], scale: Scale, workers=None, scenario=None
) -> list[Step]:
    """Every step of the run, in the order they must run; ``scenario`` (a YAML file, for a
    single paper) replaces the paper's built-in scenario."""
    if scenario is not None and len(papers) != 1:
        raise ReproduceError(
            f"--scenario {scenario}: a scenario is one paper's workcell; give --paper reach "
            "or --paper grasp with it"
        )
    makers = {"reach": reach_steps, "grasp": grasp_steps}
    return [
        step
        for paper in papers
        for seed in seeds
        for step in makers[paper](seed, scale, workers, scenario or paper)
    ]

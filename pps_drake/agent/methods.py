"""The grasp methods of Experiment 2 (grasp paper §V–VI, Figs. 4–5), each named once, here.

A method's entry says what the rest of the package asks of it: its name (``--method``, the
trials' ``method``, the results' ``NAME.reach`` ...), its final move, the paper's rates
(None for ours), its line in the report, and what the agent must have learned before it.
The command line, the experiment, the results and the report read this tuple. What a
method does is code keyed by its name: its plan in ``agent.grasp_planner.GraspPlanner.plan``,
its final move in ``agent.grasp`` and ``agent.servo`` (docs/extending.md). Plain data: the
command line imports it without loading the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple


class PaperRates(NamedTuple):
    """Grasp paper Fig. 4: the share of the 40 trials that reached, grasped and bumped."""

    reach: float
    grasp: float
    palmar_bump: float


@dataclass(frozen=True)
class GraspMethod:
    """One method of Experiment 2.

    - ``final_move``: ``"edge"`` the final edge e(n_p, n_f) of the graph, planned
      (``agent.grasp_planner.GraspPlanner.plan``); ``"jacobian"`` the off-graph move to q_p +
      v_pt Ĵ⁺ (eq. 4), planned; ``"servo"`` the agent's closed loop of looks and small steps
      from n_p (``agent.servo``, ``_servo``).
    - ``paper``: Fig. 4's rates; None for ours, beyond the paper (results say ``paper: null``).
    - ``departure``: ours only, the report's line under "How our method departs from the
      papers'".
    - ``needs``: what ``Knowledge.require`` must find in the agent file first (None:
      nothing beyond the adopted opening); ``--method all`` leaves the method out until then.
    - ``retries``: final-edge attempts after the first that one that ends without the
      reflex may make (0: one attempt, as every method of the paper).
    - ``clear_path``: the path to n_p keeps the arm's stored images off the target
      (``agent.grasp_planner.GraspPlanner.clear_paths``).
    - ``aim``: the point of the target the servo brings the hand's tip half to: ``"centre"``
      c_t, the centre of its visible pixels, or ``"top"`` the centre of its top lowered
      along the fingers half way to the surface beneath (``GraspPlanner.grasp_point``).
    - ``standoffs``: the servo's goals before the aim, in finger vectors v_p short of it.
    - ``transverse``: at the first stand-off, the wrist's sweep of looks and a turn that
      puts the opening square to the target's main axis, both seen in the plane of the
      surface the target stands on (§V.A's third condition, no learned offset).
    - ``descent``: the servo's last goal, the aim, approached in steps that aim at most this
      far (scaled pixels) from the hand as seen, so that the hand comes down onto the target
      in several looks rather than one long move (None: each step aims at the goal).
    - ``closed``: the servo closed on the target too: re-found and re-aimed at every look,
      a beam break halting the arm, an attempt that ends without the reflex retried (up to
      ``retries``) (``agent.servo``).
    - ``smooth``: no moves along the graph's edges: from the start node the servo's looks
      come while the arm moves, each step by the local models blended where the arm is,
      the arm's posture drawn towards n_p's within what leaves the hand's image unchanged
      (the null space of Ĵ).
    - ``refine``: eq. 4's configuration corrected once by the local models of the graph's
      nodes nearest it (``planning.jacobian.LocalModels.refine``), for Ĵ(n_p)'s
      extrapolation errs over the move from n_p.
    """

    name: str
    summary: str
    final_move: Literal["edge", "jacobian", "servo"]
    paper: PaperRates | None = None
    departure: str | None = None
    needs: str | None = None
    retries: int = 0
    clear_path: bool = False
    aim: Literal["centre", "top"] = "centre"
    standoffs: tuple[float, ...] = (1.0,)
    transverse: bool = False
    descent: float | None = None
    closed: bool = False
    smooth: bool = False
    refine: bool = False

    @property
    def ours(self) -> bool:
        return self.paper is None

    def paper_rates(self) -> dict[str, float | None]:
        """The paper's rates by metric, None each for ours."""
        if self.paper is None:
            return dict.fromkeys(PaperRates._fields)
        return self.paper._asdict()


GRASP_METHODS = (
    GraspMethod(
        "baseline",
        "§IV: the least-cost path to n_f, eq. 1's best candidate",
        "edge",
        PaperRates(0.90, 0.10, 0.0),
    ),
    GraspMethod(
        "cosine",
        "eq. 3: the final edge whose cosines best align the fingers with the target",
        "edge",
        PaperRates(0.825, 0.10, 0.125),
    ),
    GraspMethod(
        "cosine-jacobian",
        "eqs. 3-4: eq. 3's n_p, then eq. 4's move by the local Jacobian, off the graph",
        "jacobian",
        PaperRates(0.975, 0.45, 0.225),
    ),
    GraspMethod(
        "cosine-jacobian-refined",
        "ours: cosine-jacobian, eq. 4's configuration corrected by the local models of the "
        "nodes nearest it",
        "jacobian",
        departure="cosine-jacobian-refined (ours): cosine + local Jacobian, then one more "
        "step from eq. 4's configuration by the local models of the five nodes of N_J nearest "
        "it, blended (the paper: the estimate at any configuration is the nearest node's).",
        refine=True,
    ),
    GraspMethod(
        "cosine-servo",
        "ours: eq. 3's final edge, then eq. 4 closed on the hand as seen",
        "servo",
        departure="cosine-servo (ours): eq. 4 closed on the hand as the camera sees it, in "
        "small steps.",
    ),
    GraspMethod(
        "wrist",
        "ours: cosine-servo with the wrist turned as learned from the agent's grasps (§V.A's "
        "third condition)",
        "servo",
        departure="wrist (ours): the third grasp condition of the grasp paper's §V.A, learned "
        "from the agent's own grasps: the wrist turned so that the opening lies at a learned "
        "angle to the block's main axis.",
        needs="grasp_wrist",
    ),
    GraspMethod(
        "closed-loop",
        "ours: the servo closed on hand and target (aimed at its top, the wrist turned "
        "across it, re-aimed at every look, a stepwise descent, halted by the beam, retried)",
        "servo",
        departure="closed-loop (ours): cosine-servo along a path to n_p that keeps the arm's "
        "stored images off the target, aimed at the target's top lowered half way along the "
        "fingers rather than at the centre of its visible pixels, the wrist turned at a "
        "stand-off two finger lengths back so that the opening lies square to the target's "
        "main axis in the plane of the table (§V.A's third condition), re-aimed at the "
        "target as it is seen at every look (found again by its colour), brought down onto "
        "it in steps of a few pixels, the arm halted when "
        "the beam breaks, and, when an attempt ends without the reflex, a back-off to n_p "
        "and a new final edge, twice at most.",
        retries=2,
        clear_path=True,
        aim="top",
        standoffs=(2.0, 1.0),
        transverse=True,
        descent=4.0,
        closed=True,
    ),
    GraspMethod(
        "smooth",
        "ours: from the start along no graph edge, the arm moving as it looks, the hand led "
        "to the target by the local models, the posture drawn to eq. 3's n_p (§VII)",
        "servo",
        departure="smooth (ours): the grasp paper's future work (§VII); from the start node "
        "the arm moves along no graph edge, looking as it moves, its hand led by the inverse "
        "local Jacobians of the graph's stored hand images, blended where the arm is, "
        "towards the target's top lowered half way along the fingers as seen at every look "
        "(two and one finger vectors back along the fingers of n_p, then onto it in steps "
        "of a few pixels), its posture drawn towards n_p's in the null space of Ĵ; n_p is "
        "that of the final edge, among eq. 3's ten best, whose stored opening lies nearest "
        "square to the target's main axis (§V.A's third condition, read off the graph); "
        "the arm halted when the beam breaks; one attempt.",
        aim="top",
        standoffs=(2.0, 1.0),
        descent=4.0,
        closed=True,
        smooth=True,
    ),
)
"""In the order Experiment 2 runs them, and its results and figures list them."""

METHODS = tuple(m.name for m in GRASP_METHODS)
BY_NAME = {m.name: m for m in GRASP_METHODS}
# --help lists the paper's in its order, then ours by name.
CHOICES = (
    *(m.name for m in GRASP_METHODS if not m.ours),
    *sorted(m.name for m in GRASP_METHODS if m.ours),
    "all",
)

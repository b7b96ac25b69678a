"""The words of a reproduce run's report that are not numbers: each figure's caption, each
experiment's title beside the paper's, and how our method departs from the papers'."""

from __future__ import annotations

from pps_drake.agent.methods import GRASP_METHODS

METRICS_6 = ("reach", "avoid", "both")
FIGURE_CAPTIONS = {
    "fig5_thresholds.png": "The change threshold a_c per camera between the unchanged and "
    "changed clusters of IOUs (reach paper Fig. 5)",
    "fig6_p_bump_given_b.png": "P(Bump | B) per feature set, after babbling (P0) and after "
    "learning to reach (P1) (reach paper Fig. 6)",
    "fig8_reach.png": "Full, partial and either reaches beside the paper's (reach paper Fig. 8)",
    "fig9_reach_avoid.png": "Reach, avoid and both beside the paper's (reach paper Fig. 9)",
    "fig_practice.png": "Reach practice with the Palmar reflex: reach, grasp and Palmar bump",
    "fig_practice_placements.png": "The practice's placements as the camera sees them, by outcome",
    "fig3_openness.png": "Source grasps repeated at each gripper opening (grasp paper Fig. 3)",
    "fig_wrist.png": "The wrist's practice: grasps by the opening's offset to the target's "
    "axis, and that offset against the true angle to the block's short side",
    "fig_wrist_placements.png": "The wrist practice's placements, by outcome",
    "fig4_methods.png": "Reach, grasp and Palmar bump by method, beside the paper's "
    "(grasp paper Fig. 4)",
    "fig5_placements.png": "The 40 placements as the camera sees them, by outcome, per method "
    "(grasp paper Fig. 5)",
    "fig_cosines.png": "The final edge's pairwise cosines (§V.B), grasps against the rest",
    "fig_landing.png": "Where the final move sends the fingertips: the landing error against "
    "the final move's length, by method and outcome",
    "fig_approach.png": "Grasps by approach direction: the share grasped against the fingers' "
    "cosine with straight down on arrival",
    "fig_place.png": "Carry and place: where each carried block came to rest against the "
    "mark's centre, seen from above, and the errors' distribution (ground truth)",
}
# Each experiment's folder name in a seed's folder, with its title.
EXPERIMENTS = {
    "reach": [
        ("exp2_babble", "Experiments 2-3: babbling, perceived Bumps (reach paper §III)"),
        ("exp4_reach", "Experiment 4: learning to reach (reach paper Fig. 7)"),
        ("exp5_reach_avoid_learning", "Experiment 5: reach and avoid in the Learning Graph"),
        ("exp6_reach_avoid_sampled", "Experiment 6: reach and avoid in our sampled graph"),
        (
            "exp6_reach_avoid_literal",
            "Experiment 6 in the paper's literal graph (uniform sampling, hull swept regions)",
        ),
    ],
    "grasp": [
        ("practice", "Reach practice with the Palmar reflex (grasp paper §IV, §VI.A)"),
        ("exp1", "Experiment 1: the open gripper (grasp paper Fig. 3)"),
        ("wrist", "The wrist's practice (ours, beyond the paper)"),
        ("exp2", "Experiment 2: choosing the final edge (grasp paper Figs. 4, 5)"),
        ("exp3_place", "Experiment 3 (ours, beyond the paper): carry and place"),
    ],
}
PAPER_TITLES = {
    "reach": "Learning to reach (Juett & Kuipers, the reach paper)",
    "grasp": "Learning to grasp (Juett & Kuipers, the grasp paper)",
}

DEPARTURES = [
    "Drake's SceneGraphCollisionChecker replaces MoveIt in sampling the graphs; every edge's "
    "interpolation is collision-checked, and colliding edges are dropped.",
    "Our sampled reach graph keeps only configurations where some camera sees the gripper "
    "(hand-in-view sampling); the paper sampled uniformly. Experiment 6 runs in the paper's "
    "literal graph too (uniform, hull swept regions) where the run's scale has it.",
    "Swept regions are rendered exactly along each move (frames 0.1 rad apart) and carry when "
    "each pixel was covered (moments); the paper took the hull of the endpoints' masks.",
    "The synchronous features: a move meets an object in two cameras or more only if it "
    "covers the object in them at the same moment.",
    "Naive Bayes's planning model is tempered (a temperature fitted by cross-validation).",
    "The grasp graph is babbled around the Learning Graph's nine postures (the reach paper's "
    "experimenter-guided poses, solved here with the gripper pointing down 2 cm above the "
    "table), each joint moved by a normal step of 0.35 rad, where the depth camera sees the "
    "hand near the surface beneath it (natural-near-surface), and joins nodes closer than "
    "0.57 rad; the paper's graph came from the reach work's babbling. The grasp graph "
    "inherits the downward hand. Babbled over the whole joint box instead (hand-near-surface, "
    "the same 3000 nodes and radius, development seed 2), the graph falls into 1800 "
    "components (the largest 129 nodes, |N_J| 156) and its practice plans no grasp.",
    "Eq. 4 brings the fingers' ends (c + v of the segmented gripper, where the break beam "
    "crosses) onto the target's centre, with their local Jacobian; the paper moves the "
    "gripper segment's centre of mass, which drove our fingers into the table in all 40 "
    "trials at a development seed (and the fingertip halves' centre in all 120 at three).",
    "The grasp scenario's fingers press with the Baxter URDF's effort limit (a stiffer finger "
    "gain than the reach scenario's), so that a block between them does not slide out as the "
    "arm retreats.",
    "A perceived grasp needs the Palmar reflex holding (the gripper's state) as well as the "
    "object gone from its place and its colour touching the hand; a grasp by ground truth "
    "needs the hand to have retreated 2 cm or more with the object in it.",
    # Our grasp methods, beyond the paper's, each with its own line.
    *(m.departure for m in GRASP_METHODS if m.departure),
]

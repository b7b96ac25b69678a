"""The agent's grasp trials in the real workcell (grasp paper §V): a reflex grasp the agent
detects from its images and lets go of, judged against the plant's ground truth."""

import numpy as np
from helpers import PAD_CENTRE_BEHIND_TIP, gripper_down_at, robot_plant

from pps_drake.agent.knowledge import Knowledge
from pps_drake.experiments.grasp_trial import TARGET, GraspSetting, run_grasp_trial
from pps_drake.graph.percepts import PerceptRenderer
from pps_drake.graph.pps_graph import CameraPercepts, GraphInfo, PpsGraph
from pps_drake.graph.sampling import FeasibilityChecker
from pps_drake.scenario import DumpScenario, LoadScenario, ObjectPlacement
from pps_drake.systems.pps_agent import Task

BLOCK_XY = (0.72, 0.45)
BLOCK_HEIGHT = 0.06


def _percepts(views, finger: np.ndarray) -> CameraPercepts:
    """A grasp graph's camera percepts from rendered node views and finger vectors."""
    return CameraPercepts(
        rgb=np.stack([v.rgb for v in views]),
        gripper=np.stack([v.gripper for v in views]),
        robot=np.stack([v.gripper for v in views]),
        swept=None,
        depth=np.stack([v.depth for v in views]).astype(np.float32),
        hand_centre=np.array([v.hand_centre for v in views], float),
        finger=finger,
    )


def _chain_graph(scenario, qs) -> PpsGraph:
    """A graph of the configurations ``qs`` joined in a chain, its node percepts rendered
    as a build renders them (no finger directions: a replayed trial needs none)."""
    renderer = PerceptRenderer(scenario)
    views = [renderer.observe(q, 1.0 + k)["camera0"] for k, q in enumerate(qs)]
    percepts = _percepts(views, np.full((len(qs), 3), np.nan))
    pairs = [(k, k + 1) for k in range(len(qs) - 1)]
    edges = np.array(sorted(pairs + [(j, i) for i, j in pairs]))
    info = GraphInfo(kind="sampled", seed=0, scenario_yaml=DumpScenario(scenario))
    return PpsGraph(q=np.array(qs), edges=edges, cameras={"camera0": percepts}, info=info)


def test_a_reflex_grasp_is_perceived_from_images_and_let_go():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    centre = scenario.table_top_height + BLOCK_HEIGHT / 2
    q_home = np.array(scenario.initial_arm_position)
    # Fingers across the block's 4.5 cm side (its x axis at yaw 0), the beam 1.5 cm below
    # its top.
    across = {"fingers_along": [1, 0, 0], "along_tolerance": 0.05}
    q_above = gripper_down_at(plant, [*BLOCK_XY, centre + 0.15], q_home, **across)
    q_down = gripper_down_at(
        plant, [*BLOCK_XY, centre + 0.015 - PAD_CENTRE_BEHIND_TIP], q_above, **across
    )
    graph = _chain_graph(scenario, [q_home, q_above, q_down])
    setting = GraspSetting(
        scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    task = Task("grasp", opening=1.0, replay={"path": [0, 1], "n_f": 2, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.0))
    truth = record["truth"]
    # The plant: the reflex closed on the block, which followed the hand up to n_p.
    assert truth["grasp"] and truth["reach"] and not truth["palmar_bump"]
    assert any(TARGET in c["by"] for c in truth["closures"])
    assert truth["object_shift"] > 0.5 * truth["hand_shift"] > 0.04
    # The agent: its hand closed on something, and the object's mask followed the hand.
    assert record["hand_closed"] and 0.3 < record["opening_measured"] < 0.95
    assert record["object_followed_hand"] and record["perceived_grasp"]
    # Let go at n_p, it drops back to the table and stays there as the arm goes home.
    assert abs(truth["pose_end"][2] - scenario.table_top_height) < 0.01
    assert record["end_iou"] is not None


def test_a_reach_that_misses_the_block_is_no_grasp():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    q_home = np.array(scenario.initial_arm_position)
    aside = [BLOCK_XY[0], BLOCK_XY[1] + 0.2, scenario.table_top_height + 0.05]
    q_aside = gripper_down_at(plant, aside, q_home)
    graph = _chain_graph(scenario, [q_home, q_aside])
    setting = GraspSetting(
        scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    task = Task("grasp", opening=1.0, replay={"path": [0], "n_f": 1, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.0))
    truth = record["truth"]
    assert not truth["grasp"] and not truth["reach"] and not truth["closures"]
    assert not record["hand_closed"] and not record["perceived_grasp"]
    assert record["end_iou"] > 0.8  # the block stands where it stood


# A reach of a sampled grasp graph (seed 1, development) whose last move breaks the beam with
# the block between the fingers and knocks it away: home, three nodes, the final node.
PALMAR_BUMP_PATH = [
    [-0.627648488388044, -1.008905686641599, -0.28932844463827534, 1.7378853858822618,
     -0.15885532956966175, 1.6556743927464463, 0.2805622254228237],
    [-1.0462820013006153, -0.4954131555360277, 0.03866986815801576, 1.1017131601629213,
     0.6412686998238875, 1.2239313489283576, 0.7358922417390632],
    [-0.6132701439713848, -0.3967503940704442, 0.20051058219593276, 0.8432276735890765,
     1.6731313616387622, 0.17876220820088062, 0.6333802691580463],
    [-0.7047046021882195, -0.18620899596608242, 0.290423057229221, 0.49781256588009,
     1.4376636392780888, -0.4782138460816987, 0.2304945045759621],
    [-1.0659538250854403, 0.007957929018679533, 0.4310339589091927, 0.37302483067654935,
     2.765515066066799, -1.0051217012035794, 0.06303528190127716],
]  # fmt: skip
PALMAR_BUMP_BLOCK = (0.9677332485971197, 0.11970379445116013, 1.7786677579805537)


def test_a_palmar_bump_is_told_from_a_grasp():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    graph = _chain_graph(scenario, [np.array(q) for q in PALMAR_BUMP_PATH])
    setting = GraspSetting(
        scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    task = Task("grasp", opening=1.0, replay={"path": [0, 1, 2, 3], "n_f": 4, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*PALMAR_BUMP_BLOCK))
    truth = record["truth"]
    # The block broke the beam and the reflex closed, but it did not stay in the hand.
    assert [c["by"] for c in truth["closures"]][:1] == [[TARGET]]
    assert truth["palmar_bump"] and truth["reach"] and not truth["grasp"]
    assert truth["held_shift"] > 0.1 and truth["object_shift"] < 0.5 * truth["hand_shift"]
    # The agent felt its hand close, but saw the block stay behind: no grasp.
    assert record["hand_closed"] and record["object_followed_hand"] is False
    assert not record["perceived_grasp"]

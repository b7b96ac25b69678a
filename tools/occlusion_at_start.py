"""How much of each object of the reach-avoid environments the arm hides at n_1.

The reach paper starts every trial at n_1, "which has no initial occlusions of the object"
(§II.F). For the environments of a seed (Experiments 5-6) this renders the experimenter's
label images with the object alone in place, the arm at the graph's n_1 and then raised out
of the way, and prints, per object and camera, the fraction of the object's pixels the arm
at n_1 hides. An analysis for people: it reads ground truth.

    python tools/occlusion_at_start.py --graph sampled.h5 --seed 1
"""

from __future__ import annotations

import argparse
import copy

import numpy as np

from pps_drake.experiments.common import setting_for
from pps_drake.experiments.reach_avoid import environments
from pps_drake.graph.store import load_graph
from pps_drake.workcell.scenario import ARM_DOF, LoadScenario
from pps_drake.workcell.workcell import (
    ROBOT,
    FixDefaultCommands,
    GetPlant,
    MakeWorkcell,
    finger_positions,
)

ARM_RAISED = np.array([0.8, -1.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # above the cameras' views
HIDDEN = 0.05  # a fraction of an object's pixels worth reporting


def hidden_fractions(scenario, q_start: np.ndarray, name: str, placement) -> dict[str, float]:
    """Per camera, the fraction of object ``name``'s label pixels that the arm at
    ``q_start`` hides (1.0 where the object is out of view)."""
    one = copy.deepcopy(scenario)
    one.objects = {name: placement}
    workcell = MakeWorkcell(one)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, one)
    plant = GetPlant(workcell)
    body = plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(name))[0])
    label = int(body.index())  # the plant labels each body's geometry with its index
    pixels = {}
    for q in (q_start, ARM_RAISED):
        plant.SetPositions(
            plant.GetMyMutableContextFromRoot(context),
            plant.GetModelInstanceByName(ROBOT),
            np.r_[q[:ARM_DOF], finger_positions(1.0)],
        )
        for c in one.cameras:
            image = workcell.GetOutputPort(f"{c}.label_image").Eval(context).data[..., 0]
            pixels.setdefault(c, []).append(int(np.count_nonzero(image == label)))
    return {c: 1.0 - at / raised if raised else 1.0 for c, (at, raised) in pixels.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", required=True)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--environments", type=int, default=25)
    args = parser.parse_args()
    graph = load_graph(args.graph)
    setting = setting_for(graph, LoadScenario("reach"))  # the reach scenario's objects, in order
    q_start = graph.q[setting.home]
    flagged = 0
    for e, env in enumerate(environments(setting, args.environments, args.seed)):
        for name, placement in zip(env["objects"], env["placements"], strict=True):
            hidden = hidden_fractions(setting.scenario, q_start, name, placement)
            worst = max(hidden.values())
            flagged += worst > HIDDEN
            text = ", ".join(f"{c} {h:.2f}" for c, h in hidden.items())
            print(f"environment {e} {name}: hidden {text}{'  <--' if worst > HIDDEN else ''}")
    total = 2 * args.environments
    print(f"objects the arm at n_1 hides over {HIDDEN:.0%} of in a camera: {flagged}/{total}")


if __name__ == "__main__":
    main()

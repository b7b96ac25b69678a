"""The experiments end to end from the command line, on a few trials each."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pps_drake
from pps_drake.agent.knowledge import Knowledge, load_knowledge, save_knowledge
from pps_drake.agent.methods import GRASP_METHODS
from pps_drake.learning.features import SYNCHRONOUS, SYNCHRONOUS_COVER


def _experiment(*args):
    result = subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", "experiment", *args],
        capture_output=True,
        text=True,
        timeout=900,
    )
    return result


def _check_schema(results, experiment, names):
    assert results["experiment"] == experiment
    assert {"scenario", "graph", "seed", "trials", "metrics"} <= set(results)
    for name in names:
        entry = results["metrics"][name]
        assert set(entry) <= {"ground_truth", "perceived", "paper", "agreement"}
        assert {"ground_truth", "perceived", "paper"} <= set(entry)
        assert set(entry["ground_truth"]) == {"count", "n", "rate"}
        if entry["perceived"] is not None:  # judged both ways: how often the two agree
            agreement = entry["agreement"]
            assert agreement["n"] == entry["ground_truth"]["n"]
            gt, seen = entry["ground_truth"]["count"], entry["perceived"]["count"]
            assert abs(gt - seen) <= agreement["n"] - agreement["count"]


@pytest.mark.slow
def test_a_babble_too_short_to_learn_says_so_and_what_to_do(learning_graph_file, tmp_path):
    """With -q only the summary is printed (none of Drake's INFO lines), and a babble that
    learned no change threshold says so and names the command that would."""
    args = ["--graph", str(learning_graph_file), "--agent", str(tmp_path / "agent.json")]
    result = subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", "-q", "experiment", "babble", *args,
         "--trials", "1", "--seed", "5", "--out", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        timeout=900,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert load_knowledge(tmp_path / "agent.json").thresholds == {}
    assert "no change threshold learned in 1 move " in result.stdout
    assert "--trials 72 resumes this run" in result.stdout


@pytest.mark.slow
def test_babble_from_the_command_line(learning_graph_file, tmp_path):
    agent = tmp_path / "agent.json"
    out = tmp_path / "babble"
    result = _experiment(
        "babble",
        "--scenario",
        "reach",
        "--graph",
        str(learning_graph_file),
        "--agent",
        str(agent),
        "--trials",
        "3",
        "--seed",
        "5",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "results.json").read_text())
    _check_schema(results, "babble", ["bump"])
    assert results["trials"] == 3
    # The command that made it, as it started (pps_drake.provenance).
    assert results["provenance"]["command"][:3] == ["pps-drake", "experiment", "babble"]
    learned = load_knowledge(agent).thresholds
    assert results["thresholds"] == learned and all(0 < a < 1 for a in learned.values())
    # Every camera has its own threshold, the pooled one (saying why its own failed), or none.
    pooled, unlearned = results["thresholds_pooled"], results["thresholds_not_learned"]
    assert set(learned) | set(unlearned) == {"camera0", "camera1", "camera2"}
    assert not set(learned) & set(unlearned) and set(pooled) <= set(learned)
    assert set(results["threshold_fits"]) == set(learned)
    for camera, fit in results["threshold_fits"].items():
        assert fit["source"] == ("pooled" if camera in pooled else "own")
        assert fit["a"] == learned[camera]
    assert (out / "fig5_thresholds.png").stat().st_size > 0
    assert (out / "fig6_p_bump_given_b.png").stat().st_size > 0
    lines = (out / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 4  # header and three edges
    assert load_knowledge(agent).history[-1]["experiment"] == "babble"
    # Run again: the log is complete, nothing is redone, the results are the same.
    again = _experiment(
        "babble",
        "--scenario",
        "reach",
        "--graph",
        str(learning_graph_file),
        "--agent",
        str(tmp_path / "agent2.json"),
        "--trials",
        "3",
        "--seed",
        "5",
        "--out",
        str(out),
    )
    assert again.returncode == 0, again.stderr
    assert (out / "trials.jsonl").read_text().splitlines() == lines  # nothing was redone
    # What it learned is made again from the log alone, into the second agent file.
    assert load_knowledge(tmp_path / "agent2.json").thresholds == learned
    assert json.loads((out / "results.json").read_text())["metrics"] == results["metrics"]


def test_reach_needs_babble_first(learning_graph_file, tmp_path):
    agent = tmp_path / "agent.json"
    save_knowledge(Knowledge(), agent)
    result = _experiment(
        "reach",
        "--scenario",
        "reach",
        "--graph",
        str(learning_graph_file),
        "--agent",
        str(agent),
        "--trials",
        "1",
        "--out",
        str(tmp_path / "r"),
    )
    assert result.returncode == 2
    assert "run `pps-drake experiment babble`" in result.stderr


@pytest.fixture
def practised_agent(learning_graph_file, tmp_path):
    """An agent file after a real short practice: 16 babble edges (seed 5), from which it
    learned its cameras' thresholds and P(Bump | B)."""
    path = tmp_path / "agent.json"
    result = _experiment(
        "babble",
        *("--scenario", "reach", "--graph", str(learning_graph_file), "--agent", str(path)),
        *("--trials", "16", "--seed", "5", "--out", str(tmp_path / "practice")),
    )
    assert result.returncode == 0, result.stderr
    knowledge = load_knowledge(path)
    assert set(knowledge.thresholds) == {"camera0", "camera1", "camera2"}
    return path


@pytest.mark.slow
def test_reach_and_reach_avoid_from_the_command_line(
    learning_graph_file, practised_agent, tmp_path
):
    # One reach is too few to learn the Naive Bayes model from: reach says so, and
    # reach-avoid names reach as having run without learning it.
    few = tmp_path / "few.json"
    few.write_text(practised_agent.read_text())
    common = ["--scenario", "reach", "--graph", str(learning_graph_file), "--agent", str(few)]
    result = _experiment("reach", *common, "--trials", "1", "--out", str(tmp_path / "r1"))
    assert result.returncode == 0, result.stderr
    assert "no Naive Bayes model learned" in result.stdout
    assert "nb_accuracy not measured" in result.stdout
    result = _experiment("reach-avoid", *common, "--trials", "1", "--out", str(tmp_path / "a1"))
    assert result.returncode == 2 and "ran (1 trials) but could not learn" in result.stderr
    out = tmp_path / "reach"
    result = _experiment(
        "reach",
        "--scenario",
        "reach",
        "--graph",
        str(learning_graph_file),
        "--agent",
        str(practised_agent),
        "--trials",
        "10",
        "--seed",
        "9",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "results.json").read_text())
    _check_schema(results, "reach", ["full", "partial", "either", "nb_accuracy"])
    assert results["metrics"]["full"]["paper"] == 0.65
    # Practised on its own babbling, the agent reaches the objects it sees more often than
    # not, by the plant and as it perceives it, and learns the Naive Bayes model of
    # Experiment 4 from these reaches (reach-avoid below plans with it).
    either = results["metrics"]["either"]
    assert either["ground_truth"]["count"] > 5 and either["perceived"]["count"] > 5
    assert load_knowledge(practised_agent).naive_bayes is not None
    assert (out / "fig8_reach.png").exists()
    record = json.loads((out / "trials.jsonl").read_text().splitlines()[1])
    assert {"object", "placement", "plan", "final_d", "edges", "perceived", "ground_truth"} <= set(
        record
    )
    assert len(record["final_d"]) == 21
    # Any single trial can be run again from the log, with the same outcome.
    rerun = _experiment(
        "reach",
        "--scenario",
        "reach",
        "--graph",
        str(learning_graph_file),
        "--agent",
        str(practised_agent),
        "--out",
        str(out),
        "--rerun",
        "1",
    )
    assert rerun.returncode == 0, rerun.stderr
    assert "agrees with the logged trial" in rerun.stdout
    assert json.loads((out / "rerun_1.json").read_text())["agrees"]

    # Reach-avoid's trials are independent: two worker processes and one give the same log
    # and results (but for the wall-time rate).
    runs = {}
    for workers in ("2", "1"):
        out = tmp_path / f"avoid{workers}"
        result = _experiment(
            "reach-avoid",
            *("--scenario", "reach", "--graph", str(learning_graph_file)),
            *("--agent", str(practised_agent), "--trials", "1", "--seed", "9"),
            *("--workers", workers, "--out", str(out)),
        )
        assert result.returncode == 0, result.stderr
        results = json.loads((out / "results.json").read_text())
        results.pop("trials_per_minute")
        assert results.pop("provenance")["command"][-1] == str(out)  # its own command line
        runs[workers] = (results, (out / "trials.jsonl").read_text())
    assert runs["2"] == runs["1"]
    _check_schema(results, "reach-avoid", ["reach", "avoid", "both"])
    assert results["trials"] == 2 and results["metrics"]["avoid"]["paper"] == 0.86
    assert (out / "fig9_reach_avoid.png").exists()
    # The ablation: the same trials planned without synchronous contact, which the log's
    # header and results.json record; its plans' final feature sets have none (the agent's
    # own do: this graph has the moments).
    planned = [json.loads(x)["plan_info"] for x in runs["1"][1].splitlines()[1:]]
    assert any(SYNCHRONOUS in info["final_features"] for info in planned)
    out = tmp_path / "avoid_flat"
    result = _experiment(
        "reach-avoid",
        *("--scenario", "reach", "--graph", str(learning_graph_file)),
        *("--agent", str(practised_agent), "--trials", "1", "--seed", "9"),
        *("--workers", "1", "--without-synchronous", "--out", str(out)),
    )
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "results.json").read_text())["synchronous"] is False
    header, *records = (json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines())
    assert header["header"]["synchronous"] is False
    for record in records:
        assert not {SYNCHRONOUS, SYNCHRONOUS_COVER} & set(record["plan_info"]["final_features"])


def test_planning_model_learns_from_every_move_of_the_practice():
    from pps_drake.experiments.reach import _naive_bayes

    # 20 reaches: a far first edge that never Bumps, a grazing second one that Bumps in
    # three of four (the reach is then partial) and a final edge that Bumps.
    rng = np.random.default_rng(3)
    far, graze, hit = np.zeros(21), np.full(21, 2.0), np.full(21, 6.0)
    knowledge = Knowledge(cameras=["camera0", "camera1", "camera2"])
    records = []
    for t in range(20):
        grazed = t % 4 != 0
        edges = [
            {"d": [list(far + rng.normal(0, 0.1, 21))], "perceived_bump": [False]},
            {"d": [list(graze + rng.normal(0, 0.1, 21))], "perceived_bump": [grazed]},
            {"d": [list(hit + rng.normal(0, 0.1, 21))], "perceived_bump": [True]},
        ]
        for edge, b in zip(edges, ([], ["camera0"], ["camera0", "camera1"]), strict=True):
            edge["features"] = [b]
            knowledge.bump_table.record(b, edge["perceived_bump"][0])
        outcome = "partial" if grazed else "full"
        records.append(
            {
                "edges": edges,
                "final_d": edges[-1]["d"][0],
                "final_features": ["camera0"],
                "perceived": outcome,
                "ground_truth": outcome,
            }
        )
    metric, info = _naive_bayes(knowledge, records, seed=0)
    assert metric["ground_truth"]["n"] == 20  # the paper's figure: final edges, full or not
    assert info["planning_model"]["examples"] == 60
    assert info["planning_model"]["temperature"] == knowledge.naive_bayes.temperature >= 1.0
    # With the P(Bump | B) priors the agent plans with, as in PpsAgent._p_bump.
    priors = [knowledge.bump_table.prior(b) for b in ([], ["camera0"], ["camera0", "camera1"])]
    p = knowledge.naive_bayes.p_bump(np.stack([far, graze, hit]), np.array(priors))
    assert p[0] < priors[0] / 2 and 0.5 < p[1] < p[2]  # D says the far edge is safe


class _ScriptedRng:
    """Stands in for numpy's Generator in ``random_placement``: uniform draws from a list."""

    def __init__(self, draws):
        self.draws = list(draws)

    def uniform(self, low, high):
        return self.draws.pop(0)


def test_placements_keep_clear_of_the_arm_at_the_start_node(learning_graph_file):
    from pps_drake.experiments.common import random_placement, setting_for
    from pps_drake.graph.store import load_graph
    from pps_drake.workcell.experimenter import touches_robot
    from pps_drake.workcell.scenario import ObjectPlacement

    setting = setting_for(load_graph(learning_graph_file))
    q_home = setting.graph.q[setting.home]
    # The tall block here stands in the forearm's way at the Learning Graph's n_1.
    into_arm, clear = (0.5788, 0.5172), (0.70, 0.30)
    placed = ObjectPlacement(*into_arm, yaw=4.93)
    assert touches_robot(setting.scenario, q_home, "blue_tall_block", placed)
    assert not touches_robot(setting.scenario, q_home, "blue_tall_block", ObjectPlacement(*clear))
    draws = [np.array(into_arm), 4.93, np.array(clear), 0.5]
    placement = random_placement(setting, _ScriptedRng(draws), (), "blue_tall_block")
    assert (placement.x, placement.y, placement.yaw) == (*clear, 0.5)
    # Without an object's name only the fingertips are kept clear of (as before).
    unnamed = random_placement(setting, _ScriptedRng(draws[:2]))
    assert (unnamed.x, unnamed.y) == into_arm


@pytest.fixture(scope="module")
def grasp_chain_graph(tmp_path_factory):
    """A three-node grasp graph (home, above the block's place, down at it) as a file."""
    from helpers import save_grasp_chain

    from pps_drake.workcell.scenario import LoadScenario

    scenario = LoadScenario("grasp")
    scenario.objects = {}
    path = tmp_path_factory.mktemp("grasp") / "chain.h5"
    save_grasp_chain(scenario, path)
    return path


@pytest.mark.slow
def test_grasp_experiments_from_the_command_line(grasp_chain_graph, tmp_path):
    agent = tmp_path / "agent.json"
    common = ["--graph", str(grasp_chain_graph), "--agent", str(agent), "--seed", "3"]
    result = _experiment("grasp-openness", *common, "--out", str(tmp_path / "e1"))
    assert result.returncode == 2 and "grasp-reach" in result.stderr  # prerequisites named
    result = _experiment(
        "grasp-reach", *common, "--trials", "2", "--workers", "2", "--out", str(tmp_path / "p")
    )
    assert result.returncode == 0, result.stderr
    practice = json.loads((tmp_path / "p" / "results.json").read_text())
    _check_schema(practice, "grasp-reach", ["reach", "grasp", "palmar_bump"])
    assert practice["trials"] == 2 and practice["opening"] == 1.0
    records = [json.loads(x) for x in (tmp_path / "p" / "trials.jsonl").read_text().splitlines()]
    assert [r["trial"] for r in records[1:]] == [0, 1]
    # Ground truth and perception agree with the records they summarise.
    grasps = sum(r["truth"]["grasp"] for r in records[1:])
    assert practice["metrics"]["grasp"]["ground_truth"]["count"] == grasps
    knowledge = load_knowledge(agent)
    assert knowledge.grasp["practice"]["sources"] == [
        r["trial"] for r in records[1:] if r["perceived_grasp"]
    ]
    if knowledge.grasp["practice"]["sources"]:  # Experiment 1 re-places each source's block
        result = _experiment("grasp-openness", *common, "--out", str(tmp_path / "e1"))
        assert result.returncode == 0, result.stderr
        e1 = json.loads((tmp_path / "e1" / "results.json").read_text())
        assert e1["measures"]["repeats_per_opening"] == 3
        sources = len(knowledge.grasp["practice"]["sources"])
        assert e1["trials"] == 21 * 3 * sources
        repeats = [
            json.loads(x) for x in (tmp_path / "e1" / "trials.jsonl").read_text().splitlines()
        ]
        placements = {tuple(r["placement"]) for r in repeats[1:]}
        assert len(placements) == 3 * sources  # three re-placements, each at every opening
        knowledge = load_knowledge(agent)
    knowledge.grasp["opening"] = 1.0  # as if Experiment 1 had adopted it
    save_knowledge(knowledge, agent)
    result = _experiment("grasp", *common, "--method", "wrist", "--out", str(tmp_path / "w2"))
    assert result.returncode == 2 and "grasp-wrist" in result.stderr  # not practised yet
    # This three-node graph has no local models: no servo, no wrist sweep, nothing to learn.
    result = _experiment("grasp-wrist", *common, "--trials", "1", "--out", str(tmp_path / "w"))
    assert result.returncode == 0, result.stderr
    wrist = json.loads((tmp_path / "w" / "results.json").read_text())["wrist"]
    assert wrist["offset"] is None and wrist["turned"] == 0 and "no grasp" in wrist["why"]
    assert "wrist" not in load_knowledge(agent).grasp
    out = tmp_path / "e2"
    result = _experiment("grasp", *common, "--trials", "1", "--out", str(out))
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "results.json").read_text())
    # ``all``: every method of the registry but those that need what was not yet learned.
    ran = [m.name for m in GRASP_METHODS if m.needs is None]
    assert "wrist" not in ran and {"cosine-jacobian-refined", "smooth"} <= set(ran)
    names = [f"{m}.{k}" for m in ran for k in ("reach", "grasp", "grasp_first")]
    _check_schema(results, "grasp", names)
    assert results["paper_experiment"] == 2 and results["trials"] == len(ran)
    assert results["metrics"]["cosine-jacobian.grasp"]["paper"] == 0.45
    assert results["metrics"]["cosine-servo.grasp"]["paper"] is None  # ours: no paper number
    assert results["metrics"]["closed-loop.grasp"]["paper"] is None
    assert results["metrics"]["smooth.grasp"]["paper"] is None
    records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()[1:]]
    measures = results["measures"]
    assert measures["placements_with_candidate"]["n"] == 1
    for m in ("baseline", "closed-loop"):  # one attempt, and closed-loop's up to three
        first, within = (results["metrics"][f"{m}.{k}"] for k in ("grasp_first", "grasp"))
        assert first["ground_truth"]["count"] <= within["ground_truth"]["count"]
        assert first["paper"] is None and measures[f"{m}.attempts"]["n"] == 1
    assert measures["baseline.attempts"]["trials_by_attempts"]["1"] == 1
    for key in ("duration_s", "path_rad", "stops"):  # issue 47's measures, every method
        planned = [r for r in records if r["method"] == "baseline" and r["truth"]["planned"]]
        assert measures[f"baseline.{key}"]["n"] == len(planned)
    landing = measures["cosine-jacobian.landing_error_cm"]
    cj = [r["truth"] for r in records if r["method"] == "cosine-jacobian" and r["truth"]["planned"]]
    assert landing["n"] == len(cj) and "cosine-servo.landing_error_cm" not in measures
    if cj:
        assert landing["3d"]["median"] == pytest.approx(cj[0]["landing_error_cm"])
        assert landing["3d"]["median"] >= landing["xy"]["median"] > 0
    figures = ("fig4_methods.png", "fig5_placements.png", "fig_cosines.png", "fig_landing.png")
    for figure in (*figures, "fig_approach.png"):
        assert (out / figure).stat().st_size > 0
    # A grasp trial runs again alone from its record and the agent file, with its outcome.
    rerun = _experiment("grasp", *common, "--out", str(out), "--rerun", "0")
    assert rerun.returncode == 0, rerun.stderr
    assert "agrees with the logged trial" in rerun.stdout
    # Experiment 3 (ours): carry and place, its results counted over every trial.
    place = tmp_path / "e3"
    result = _experiment("grasp-place", *common, "--trials", "2", "--out", str(place))
    assert result.returncode == 0, result.stderr
    results = json.loads((place / "results.json").read_text())
    _check_schema(results, "grasp-place", ["grasp", "dropped", "place"])
    assert results["trials"] == 2 and results["paper_experiment"] is None
    records = [json.loads(line) for line in (place / "trials.jsonl").read_text().splitlines()[1:]]
    assert all("mark_placement" in r and "place" in r["truth"] for r in records)
    placed = sum(r["truth"]["place"] for r in records)
    assert results["metrics"]["place"]["ground_truth"]["count"] == placed
    carried = [r["truth"]["place_error_cm"] for r in records if r["truth"]["carried"]]
    error = results["measures"]["place_error_cm"]
    assert error["n"] == len(carried) == results["measures"]["carried"]["count"]
    assert (place / "fig_place.png").stat().st_size > 0


def test_grasp_place_needs_the_adopted_opening_and_a_mark_in_view(grasp_chain_graph, tmp_path):
    """Bad input, refused before the first trial: an agent that has not practised grasping
    is told which experiment comes first; a scenario's mark out of the camera's view is
    refused by its key."""
    agent = tmp_path / "agent.json"
    common = ["--graph", str(grasp_chain_graph), "--agent", str(agent), "--seed", "3"]
    result = _experiment("grasp-place", *common, "--out", str(tmp_path / "e3"))
    assert result.returncode == 2 and "grasp-reach" in result.stderr
    assert not (tmp_path / "e3" / "trials.jsonl").exists()
    knowledge = Knowledge()
    practice = {"seed": 3, "graph": "0" * 40, "out": str(tmp_path), "sources": []}
    knowledge.grasp.update(practice=practice, opening=1.0)
    save_knowledge(knowledge, agent)
    # The grasp scenario with the mark off the table, behind the robot.
    grasp_yaml = (Path(pps_drake.__file__).parent / "scenarios" / "grasp.yaml").read_text()
    objects = "objects:\n  red_block: {x: 0.66, y: 0.30, yaw: 0.3}\n"
    assert objects in grasp_yaml
    away = tmp_path / "away.yaml"
    away.write_text(grasp_yaml.replace(objects, objects + "  blue_mark: {x: -0.3, y: -0.9}\n"))
    out = tmp_path / "f"
    result = _experiment("grasp-place", *common, "--scenario", str(away), "--out", str(out))
    assert result.returncode == 2, result.stderr
    assert "objects.blue_mark" in result.stderr and "table top" in result.stderr
    assert not (out / "trials.jsonl").exists()

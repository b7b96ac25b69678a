"""Bad input through the real command line: a one-line error (exit code 2) that names what
is wrong and where, nothing half-written left behind; and results that are not wrong (a
torn log line, a rerun that does not count twice, pooling that does not count twice).

Every command here fails before any simulation, or finishes from a log that is already
complete, on graphs of three nodes."""

import json
import os
import re
import subprocess
import sys
from dataclasses import asdict

import numpy as np
import pytest

from pps_drake.agent.knowledge import Knowledge, load_knowledge, save_knowledge
from pps_drake.workcell.scenario import DumpScenario, LoadScenario, ObjectPlacement


def _command(args):
    return [sys.executable, "-m", "pps_drake.cli", *map(str, args)]


def _cli(*args):
    return subprocess.run(_command(args), capture_output=True, text=True, timeout=300)


def _cli_all(*commands):
    """Runs the commands side by side (each fails in about a second, mostly importing);
    returns their results in order."""
    processes = [
        subprocess.Popen(_command(c), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for c in commands
    ]
    results = []
    for command, process in zip(commands, processes, strict=True):
        out, err = process.communicate(timeout=300)
        results.append(subprocess.CompletedProcess(command, process.returncode, out, err))
    return results


def _fails(result, *words):
    """Exit code 2 and an error line naming each of ``words``, no traceback."""
    assert result.returncode == 2, (result.args, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert "error: " in last, result.stderr
    for word in words:
        assert str(word) in last, (word, last)


def _all_fail(cases):
    """``cases``: (command, words the error names); all run side by side."""
    for result, (_, words) in zip(_cli_all(*(c for c, _ in cases)), cases, strict=True):
        _fails(result, *words)


@pytest.fixture(scope="module")
def tiny_graph(tmp_path_factory):
    """A three-node sampled graph of the reach scenario (hull swept regions: no videos)."""
    path = tmp_path_factory.mktemp("graphs") / "tiny.h5"
    result = _cli(
        "build-graph", "--nodes", 3, "--k", 2, "--swept", "hull", "--seed", 1, "--workers", 1,
        "--out", path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return path


@pytest.fixture(scope="module")
def grasp_graph(tmp_path_factory):
    path = tmp_path_factory.mktemp("graphs") / "grasp.h5"
    result = _cli(
        "build-graph", "--scenario", "grasp", "--nodes", 3, "--k", 2, "--workers", 1, "--out", path
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return path


@pytest.fixture
def reach_agent(tmp_path):
    """An agent file as babbling in the reach scenario leaves it: three cameras."""
    cameras = ["camera0", "camera1", "camera2"]
    path = tmp_path / "reach_agent.json"
    save_knowledge(Knowledge(thresholds={c: 0.8 for c in cameras}, cameras=cameras), path)
    return path


def _babble(graph, agent, out, *more):
    return _cli("experiment", "babble", "--graph", graph, "--agent", agent, "--out", out, *more)


def _babble_log(graph_path, out, seed, edges, torn=""):
    """A babble log as a run of ``edges`` edges at ``seed`` leaves it (the records made
    up: no object ever moves), with ``torn`` appended as an unfinished last line."""
    from pps_drake.graph.store import load_graph
    from pps_drake.workcell.scenario import LoadScenario

    graph = load_graph(graph_path)
    objects = list(LoadScenario("reach").objects)  # the babble's choice among them
    name = objects[int(np.random.default_rng(seed).integers(len(objects)))]
    header = {"experiment": "babble", "graph": graph.digest(), "seed": seed, "object": name}
    lines = [{"header": header}]
    for t in range(edges):
        i, j = (int(v) for v in graph.edges[t % graph.num_edges])
        lines.append(
            {
                "trial": t,
                "edge": t % graph.num_edges,
                "i": i,
                "j": j,
                "start_node": i,
                "end_node": j,
                "features": [[]],
                "ious": [{c: 0.95 + 0.01 * t for c in sorted(graph.cameras)}],
                "perceived_bump": [False],
                "moved": [False],
                "poses_after": {name: [0.7, 0.3, 0.77, 0.0, 0.0, 0.0]},
                "object": name,
                "placed": None,
            }
        )
    out.mkdir(parents=True, exist_ok=True)
    log = out / "trials.jsonl"
    log.write_text("".join(json.dumps(line) + "\n" for line in lines) + torn)
    return log


# ----------------------------------------------------------------- counts and numbers
def test_bad_numbers_are_refused_before_anything_is_written(tiny_graph, grasp_graph, tmp_path):
    agent, out = tmp_path / "agent.json", tmp_path / "out"
    babble = ["experiment", "babble", "--graph", tiny_graph, "--agent", agent, "--out", out]
    practice = ["experiment", "grasp-reach", "--graph", grasp_graph, "--agent", agent]
    build = ["build-graph", "--nodes", 3, "--k", 2, "--out", tmp_path / "g.h5"]
    _all_fail(
        [
            ([*babble, "--trials", "0"], ["--trials", "0"]),
            ([*babble, "--trials", "-2"], ["--trials", "-2"]),
            ([*babble, "--seed", "-1"], ["--seed", "-1"]),
            ([*practice, "--workers", "0", "--out", out], ["--workers", "0"]),
            ([*build, "--workers", "0"], ["--workers", "0"]),
            ([*build, "--workers", "-1"], ["--workers", "-1"]),
            ([*build, "--radius", "-1"], ["radius -1"]),
            ([*build, "--frame-step", "nan"], ["--frame-step", "nan"]),
            (["sim", "--duration", "nan", "--out", out], ["--duration", "nan"]),
            (["sim", "--duration", "inf", "--out", out], ["--duration", "inf"]),
            (["sim", "--duration", "-1", "--out", out], ["--duration", "-1"]),
        ]
    )
    assert list(tmp_path.iterdir()) == []


def test_k_as_large_as_the_graph_is_refused_and_leaves_no_checkpoint(tmp_path):
    out = tmp_path / "g.h5"
    _fails(_cli("build-graph", "--nodes", 3, "--k", 3, "--out", out), "k 3", "3")
    assert list(tmp_path.iterdir()) == []  # no .partial whose --resume would fail again


# ----------------------------------------------------------------- what a graph serves
def test_an_experiment_refuses_a_graph_that_cannot_serve_it(tiny_graph, grasp_graph, tmp_path):
    """The reach paper's experiments need the edges' swept regions, the grasp paper's a
    depth camera: refused before the first trial, with nothing written."""
    none = tmp_path / "none.h5"
    built = _cli(
        "build-graph", "--nodes", 3, "--k", 2, "--swept", "none", "--seed", 1, "--workers", 1,
        "--out", none,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    agent, out = tmp_path / "agent.json", tmp_path / "out"
    common = ["--agent", agent, "--trials", 1, "--out", out]
    _all_fail(
        [
            (["experiment", "babble", "--graph", none, *common], ["none.h5", "swept regions"]),
            (
                ["experiment", "babble", "--scenario", "grasp", "--graph", grasp_graph, *common],
                ["grasp.h5", "babble", "swept regions", "'none'"],
            ),
            (
                [
                    "experiment",
                    "grasp-reach",
                    "--scenario",
                    "reach",
                    "--graph",
                    tiny_graph,
                    *common,
                ],
                ["tiny.h5", "grasp-reach", "no depth"],
            ),
        ]
    )
    assert not out.exists() and not agent.exists()


# ----------------------------------------------------------------- files and folders
def test_a_file_where_a_folder_belongs_and_the_other_way_round(tiny_graph, tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    a_folder = tmp_path / "a_folder"
    a_folder.mkdir()
    agent, out = tmp_path / "agent.json", tmp_path / "out"
    babble = ["experiment", "babble", "--graph", tiny_graph, "--trials", 1]
    build = ["build-graph", "--nodes", 3, "--k", 2]
    _all_fail(
        [
            ([*babble, "--agent", agent, "--out", a_file], ["--out", a_file, "is a file"]),
            ([*babble, "--agent", a_folder, "--out", out], [a_folder, "directory"]),
            ([*babble, "--agent", a_file / "a.json", "--out", out], [a_file, "is a file"]),
            (["sim", "--out", a_file], ["--out", a_file, "is a file"]),
            ([*build, "--out", a_folder], ["--out", a_folder, "folder"]),
            ([*build, "--out", a_file / "g.h5"], [a_file, "is a file"]),
            (["graph-info", tiny_graph, "--plot", tmp_path / "x.txt"], ["--plot", "x.txt", ".png"]),
            (["graph-info", tiny_graph, "--plot", a_folder], ["--plot", a_folder, "folder"]),
            (["graph-info", a_folder], [a_folder, "is a directory"]),
            # An empty name (an unset shell variable) is not the working folder.
            ([*babble, "--agent", agent, "--out", ""], ["--out", "is empty"]),
            (["sim", "--out", ""], ["--out", "is empty"]),
            ([*build, "--out", ""], ["--out", "is empty"]),
            ([*babble, "--agent", "", "--out", out], ["--agent", "is empty"]),
        ]
    )
    # Nothing was written anywhere, and the file is as it was.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "a_folder"]
    assert list(a_folder.iterdir()) == [] and a_file.read_text() == "not a folder"


def test_an_output_that_cannot_be_written_is_named_before_the_work(tiny_graph, tmp_path):
    """/proc/self takes no new files, even from root: every output there is refused at
    once, and nothing is written elsewhere."""
    nowhere = "/proc/self/pps_drake"
    agent, out = tmp_path / "agent.json", tmp_path / "out"
    babble = ["experiment", "babble", "--graph", tiny_graph, "--trials", 1]
    _all_fail(
        [
            ([*babble, "--agent", f"{nowhere}.json", "--out", out], [nowhere, "cannot be written"]),
            (
                [*babble, "--agent", agent, "--out", nowhere],
                ["--out", nowhere, "cannot be written"],
            ),
            (["sim", "--out", nowhere], ["--out", nowhere, "cannot be written"]),
            (
                ["build-graph", "--nodes", 3, "--out", f"{nowhere}.h5"],
                [nowhere, "cannot be written"],
            ),
            (["reproduce", "--quick", "--out", nowhere], ["--out", nowhere, "cannot be written"]),
            (
                ["replay", out, "--graph", tiny_graph, "--trial", 0, "--html", f"{nowhere}.html"],
                ["--html", nowhere, "cannot be written"],
            ),
        ]
    )
    assert list(tmp_path.iterdir()) == []


def test_agent_files_of_the_wrong_shape_are_named(tiny_graph, reach_agent, tmp_path):
    data = json.loads(reach_agent.read_text())
    contents = {
        "list.json": ("[1, 2]", ["is a list", "expected an object"]),
        "thresholds.json": (
            json.dumps(data | {"thresholds": "0.8"}),
            ["'thresholds'", "the string '0.8'"],
        ),
        "threshold.json": (
            json.dumps(data | {"thresholds": {"camera0": "high"}}),
            ["'thresholds.camera0'", "the string 'high'"],
        ),
    }
    cases = []
    for name, (content, words) in contents.items():
        (tmp_path / name).write_text(content)
        command = ["experiment", "reach", "--graph", tiny_graph, "--agent", tmp_path / name]
        cases.append(([*command, "--out", tmp_path / "out"], [tmp_path / name, *words]))
    _all_fail(cases)
    for name, (content, _) in contents.items():
        assert (tmp_path / name).read_text() == content
    assert not (tmp_path / "out").exists()


def test_a_reach_agent_is_refused_in_the_grasp_scenario(grasp_graph, reach_agent, tmp_path):
    before = reach_agent.read_text()
    out = tmp_path / "practice"
    result = _cli(
        "experiment", "grasp-reach", "--graph", grasp_graph, "--agent", reach_agent,
        "--trials", 1, "--out", out,
    )  # fmt: skip
    _fails(result, str(reach_agent), "camera0, camera1, camera2", str(grasp_graph))
    assert reach_agent.read_text() == before and not out.exists()


# ----------------------------------------------------------------- logs and reruns
def test_an_out_folder_of_another_run_is_named(tiny_graph, tmp_path):
    out = tmp_path / "babble"
    log = _babble_log(tiny_graph, out, seed=1, edges=2)
    before = log.read_text()
    result = _babble(tiny_graph, tmp_path / "agent.json", out, "--seed", 2, "--trials", 2)
    _fails(result, str(log), "seed 1, not 2", "another --out")
    assert log.read_text() == before and not (tmp_path / "agent.json").exists()


def test_a_finished_babble_is_not_cut_to_fewer_trials(tiny_graph, tmp_path):
    out = tmp_path / "babble"
    log = _babble_log(tiny_graph, out, seed=1, edges=3)
    before = log.read_text()
    result = _babble(tiny_graph, tmp_path / "agent.json", out, "--seed", 1, "--trials", 2)
    _fails(result, "3 finished edges", "--trials 2", "--trials 3")
    assert log.read_text() == before and not (tmp_path / "agent.json").exists()
    assert not (out / "results.json").exists()


@pytest.mark.slow  # a graph built, about 20 s
def test_a_graph_built_with_overrides_names_them_to_an_experiment(tmp_path):
    graph = tmp_path / "set.h5"
    built = _cli(
        "build-graph", "--nodes", 3, "--k", 2, "--swept", "hull", "--seed", 1, "--workers", 1,
        "--set", "beam_samples: 5", "--out", graph,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    result = _cli("experiment", "babble", "--graph", graph, "--agent", tmp_path / "a.json",
                  "--out", tmp_path / "b")  # fmt: skip
    _fails(result, "another scenario than 'reach'", "'beam_samples' is", "5 in the graph",
           "--scenario")  # fmt: skip
    assert not (tmp_path / "b").exists() and not (tmp_path / "a.json").exists()


def test_a_file_name_no_file_system_holds_is_refused_in_one_line(tmp_path):
    long = tmp_path / ("g" * 300 + ".h5")
    _fails(_cli("graph-info", long), "File name too long", "(", "shorter name")


def test_a_rerun_at_another_seed_than_its_log_is_refused(tiny_graph, tmp_path):
    out = tmp_path / "babble"
    log = _babble_log(tiny_graph, out, seed=1, edges=2)
    before = log.read_text()
    result = _babble(tiny_graph, tmp_path / "agent.json", out, "--seed", 5, "--rerun", 0)
    _fails(result, "--seed 5", "run at seed 1", "--seed 1")
    assert log.read_text() == before and not (out / "rerun_0.json").exists()


@pytest.mark.slow
def test_a_torn_last_line_is_dropped_and_a_rerun_counts_once(tiny_graph, tmp_path):
    out, agent = tmp_path / "babble", tmp_path / "agent.json"
    log = _babble_log(tiny_graph, out, seed=1, edges=2)
    whole = log.read_text()
    log.write_text(whole + '{"trial": 2, "edge": 0, "i"')  # killed while writing trial 2
    result = _babble(tiny_graph, agent, out, "--seed", 1, "--trials", 2)
    assert result.returncode == 0, result.stderr
    assert "torn last line" in result.stderr and "2 whole trials kept" in result.stderr
    assert log.read_text() == whole
    assert json.loads((out / "results.json").read_text())["trials"] == 2
    # The same command again: the results as they were, one entry in the agent's history.
    again = _babble(tiny_graph, agent, out, "--seed", 1, "--trials", 2)
    assert again.returncode == 0, again.stderr
    assert "torn" not in again.stderr and log.read_text() == whole
    history = load_knowledge(agent).history
    assert [(h["experiment"], h["edges"]) for h in history] == [("babble", 2)]


# ----------------------------------------------------------------- pooling
def _results(path, seed, kind, count=3):
    from pps_drake.experiments.results import metric

    data = {
        "experiment": "babble",
        "paper_experiment": None,
        "scenario": "reach",
        "graph_kind": kind,
        "seed": seed,
        "trials": 10,
        "metrics": {"bump": metric(count, 10, count, paper=None)},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))
    return path


def test_pool_refuses_a_run_counted_twice(tmp_path):
    a = _results(tmp_path / "a" / "results.json", 1, "sampled")
    b = _results(tmp_path / "b" / "results.json", 1, "sampled")
    _all_fail([(["pool", a, a], [a, "twice"]), (["pool", a, b], [a, b, "seed 1"])])


def test_pool_refuses_mixed_graph_kinds_unless_asked(tmp_path):
    a = _results(tmp_path / "a" / "results.json", 1, "learning")
    b = _results(tmp_path / "b" / "results.json", 2, "sampled")
    _fails(_cli("pool", a, b), f"{a}: learning", f"{b}: sampled", "--mixed-graphs")
    result = _cli("pool", a, b, "--mixed-graphs")
    assert result.returncode == 0, result.stderr
    assert "graphs of kinds learning, sampled" in result.stdout and "6/20" in result.stdout


# ----------------------------------------------------------------- graph-info
def test_graph_info_shows_the_settings_of_its_kind(tiny_graph, tmp_path):
    from pps_drake.graph.build import BuildSettings
    from pps_drake.graph.store import load_graph, save_graph

    result = _cli("graph-info", tiny_graph)
    assert result.returncode == 0, result.stderr
    assert "moments        not built (hull swept regions)" in result.stdout
    settings = json.loads(result.stdout.split("settings")[1].splitlines()[0])
    assert settings == {"k": 2, "nodes": 3, "sampling": "uniform", "swept": "hull"}
    # A Learning Graph's settings hold the sampled graph's defaults: none of them apply.
    graph = load_graph(tiny_graph)
    graph.info.kind = "learning"
    graph.info.settings = asdict(BuildSettings(kind="learning"))
    learning = tmp_path / "learning.h5"
    save_graph(graph, learning)
    info = json.loads(_cli("graph-info", learning, "--json").stdout)
    assert info["settings"] == {"arm_moments": False, "swept": "exact"}
    text = _cli("graph-info", learning).stdout
    assert "1001" not in text and "seed           none (recorded poses)" in text


# ----------------------------------------------------------------- --help
def test_help_names_every_argument_and_its_defaults():
    from pps_drake.commands import build_graph
    from pps_drake.commands import experiment as experiment_command
    from pps_drake.experiments import grasp, grasp_repeats, run
    from pps_drake.graph.percepts import FRAME_STEP

    assert build_graph.FRAME_STEP == FRAME_STEP
    assert {k: experiment_command.TRIALS[k] for k in run.DEFAULT_TRIALS} == run.DEFAULT_TRIALS
    assert (experiment_command.TRIALS["grasp"], experiment_command.TRIALS["grasp-reach"]) == (
        grasp.PLACEMENTS,
        grasp.PRACTICE_LIMIT,
    )
    assert experiment_command.TRIALS["grasp-reach-grasps"] == grasp.SOURCE_GRASPS
    assert experiment_command.TRIALS["grasp-wrist"] == grasp_repeats.WRIST_PRACTICE
    assert experiment_command.WRIST_OFFSETS == grasp_repeats.WRIST_OFFSETS
    helps = {}
    commands = ("sim", "build-graph", "experiment", "pool", "graph-info", "reproduce")
    names = experiment_command.NAMES
    asked = [[c] for c in commands] + [["experiment", name] for name in names]
    results = _cli_all(*([*c, "--help"] for c in asked))
    for command, result in zip(asked, results, strict=True):
        assert result.returncode == 0, result.stderr
        # One line, without the hyphens argparse breaks lines at.
        helps[" ".join(command)] = re.sub(r"(\w)- (\w)", r"\1-\2", " ".join(result.stdout.split()))
    build, experiment = helps["build-graph"], helps["experiment"]
    assert "FRAME_STEP)" not in build and "default 0.1)" in build
    assert "--seed SEED seed of the sampled nodes" in build
    assert "--kind {sampled,learning} sampled:" in build
    assert "--swept {exact,hull,none} the gripper's swept regions" in build
    assert all(f" {name} " in experiment for name in names)
    assert "experiment NAME --help" in experiment
    # Each experiment's own page: its --trials, its own options and not the others'.
    one = {name: helps[f"experiment {name}"] for name in names}
    assert all("--seed SEED seed of" in page and "(default 0)" in page for page in one.values())
    assert "--trials TRIALS edges to babble (default the paper's 72)" in one["babble"]
    assert "reaches (default the paper's 100)" in one["reach"]
    assert "environments of two trials each (default the paper's 25)" in one["reach-avoid"]
    assert "(default: until 6 grasps, at most 300)" in one["grasp-reach"]
    assert "placements, at 12 offsets each (default 10)" in one["grasp-wrist"]
    assert "placements per method (default the paper's 40)" in one["grasp"]
    assert "--trials" not in one["grasp-openness"]
    assert "--method" in one["grasp"] and "--method" not in one["babble"]
    assert "--without-synchronous" in one["reach-avoid"]
    assert "--without-synchronous" not in one["grasp"]
    assert "babble (Experiments 2-3) -> reach (Experiment 4) -> reach-avoid" in experiment
    assert "grasp-reach (practice until 6 grasps) -> grasp-openness" in experiment
    assert "Rerunning the same command into the same --out resumes it" in experiment
    assert "file graph file (.h5) from build-graph" in helps["graph-info"]
    again = helps["reproduce"]
    assert "--paper {reach,grasp,both} (default both)" in again
    assert "--seeds SEEDS seeds, comma-separated" in again and "(default 1)" in again
    assert "Run it again with the same arguments to resume" in again
    bad = _cli_all(
        ["reproduce", "--seeds", "1,1", "--out", "x"],
        ["reproduce", "--seeds", "a"],
        ["reproduce", "--seeds", "1,,2"],
    )
    assert all(r.returncode == 2 for r in bad)
    assert "a seed is given twice in '1,1'" in bad[0].stderr and "got 'a'" in bad[1].stderr
    assert "an empty seed in '1,,2'" in bad[2].stderr


def test_reproduce_names_a_cut_off_steps_file_and_a_ray_address_that_answers_nothing(tmp_path):
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "steps.json").write_text('{"settings": {"papers": ["reach"], "seeds": [1')
    other = tmp_path / "other"
    other.mkdir()
    (other / "steps.json").write_text("[1, 2]")
    _all_fail(
        [
            (["reproduce", "--quick", "--out", cut], [cut / "steps.json", "cut off"]),
            (["reproduce", "--quick", "--out", other], [other / "steps.json", "'steps'"]),
            (
                ["reproduce", "--quick", "--paper", "grasp", "--scenario", cut, "--out", other],
                ["--scenario", cut, "is a folder", "grasp, reach"],
            ),
        ]
    )
    pytest.importorskip("ray")
    nothing = "127.0.0.1:9"  # the discard port, closed here: the connection is refused
    ray = _command(["reproduce", "--quick", "--engine", "ray", "--out", tmp_path / "ray"])
    environment = {**os.environ, "RAY_ADDRESS": nothing}
    result = subprocess.run(ray, capture_output=True, text=True, timeout=120, env=environment)
    _fails(result, f"RAY_ADDRESS={nothing}", "nothing answered")
    assert not (tmp_path / "ray" / "steps.json").exists()


def test_a_users_models_and_placements_through_the_command_line(tmp_path):
    """A scenario names its models the ways a user writes paths; a model Drake cannot use,
    objects inside each other and a placement outside the room are one line each."""
    mine = tmp_path / "mine"
    mine.mkdir()
    link = '<link name="brick"><inertial><mass>0.1</mass></inertial><collision name="c">'
    link += "<geometry><box><size>0.04 0.04 0.04</size></box></geometry></collision></link>"
    (mine / "brick.sdf").write_text(f"<sdf version='1.9'><model name='m'>{link}</model></sdf>")
    (mine / "broken.sdf").write_text("<sdf version='1.9'><model name='m'><link name='a'>")
    good = mine / "good.yaml"  # the grasp workcell, its block replaced by the user's brick
    grasp = LoadScenario("grasp")
    grasp.objects = {"brick": ObjectPlacement(x=0.7, y=0.4, model="brick.sdf")}
    good.write_text(DumpScenario(grasp))
    broken = mine / "broken.yaml"
    broken.write_text("objects: {brick: {model: ./broken.sdf, x: 0.7, y: 0.4}}")
    out = tmp_path / "out"
    inside = "objects: {green_cube: {x: 0.6, y: 0.3}, red_block: {x: 0.6, y: 0.31}}"
    _all_fail(
        [
            (["sim", "--scenario", broken, "--out", out], [broken, "broken.sdf", "Drake cannot"]),
            (["sim", "--set", inside, "--out", out], ["objects.red_block", "inside each other"]),
            (
                [
                    "sim",
                    "--scenario",
                    "grasp",
                    "--set",
                    "objects: {red_block: {x: .inf}}",
                    "--out",
                    out,
                ],
                ["objects.red_block.x", "finite"],
            ),
            (
                [
                    "sim",
                    "--scenario",
                    "grasp",
                    "--set",
                    "objects: {red_block: {y: 1.0e+308}}",
                    "--out",
                    out,
                ],
                ["objects.red_block.y", "in the room"],
            ),
        ]
    )
    assert not out.exists()
    # The good one runs, from another folder than the scenario's.
    result = subprocess.run(
        _command(["sim", "--scenario", good, "--duration", 0.05, "--out", out]),
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert (out / "camera0_color.png").is_file()


def test_an_agent_file_that_is_the_runs_folder_is_named_so(tmp_path):
    """Issue 45, fifth probe (lesser): ``--agent X --out X`` where neither exists used to say
    "X: is a directory" of a folder the user never made; now it names the clash, and makes
    nothing."""
    same = tmp_path / "X"
    result = _cli("experiment", "babble", "--graph", str(tmp_path / "g.h5"), "--agent", str(same),
                  "--out", str(same))  # fmt: skip
    assert result.returncode == 2
    assert "--agent" in result.stderr and "name the same path" in result.stderr
    assert not same.exists()

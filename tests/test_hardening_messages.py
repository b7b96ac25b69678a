"""The seventh probe's last findings (issue 45): impossible agent-file values, a loop of
symbolic links, a graph file cut short, a lock file whose name is too long, Drake's and
YAML's errors, argparse's usage block and a Ctrl-C before anything was finished. Each is
refused or said in one line that names the file, key or value; none runs a simulation."""

import errno
import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from pps_drake.agent.agent_file import MAX_COUNT, AgentFileError, validate
from pps_drake.agent.knowledge import Knowledge
from pps_drake.cli import _resume_hint, build_parser
from pps_drake.commands.args import UsageError, named_path
from pps_drake.files import hold_lock
from pps_drake.graph.store import GraphFileError, load_graph
from pps_drake.learning.bump_table import BumpTable
from pps_drake.workcell.scenario import LoadScenario, ScenarioError

AGENT = Path(__file__).parent / "data/reach_agent.json"


def _agent(change) -> dict:
    data = json.loads(AGENT.read_text())
    change(data)
    return data


def test_agent_values_no_experiment_writes_are_refused_by_key():
    validate(_agent(lambda d: None))  # the stored agent itself holds
    with pytest.raises(AgentFileError, match="'format_version' is True, expected 1"):
        validate(_agent(lambda d: d.update(format_version=True)))  # True == 1 in Python
    name = next(iter(json.loads(AGENT.read_text())["bump_table"]["moves"]))
    for count in (10**400, MAX_COUNT + 1):
        data = _agent(lambda d, c=count: d["bump_table"]["moves"].update({name: c}))
        with pytest.raises(AgentFileError, match=f"bump_table.moves.{name}.*0 to {MAX_COUNT}"):
            validate(data)


def test_a_bump_set_naming_a_camera_the_graph_lacks_is_refused():
    cameras = ["camera0", "camera1", "camera2"]
    table = BumpTable(moves={"camera0+synchronous": 4, "camera0+camera7": 3}, bumps={})
    knowledge = Knowledge(thresholds={c: 0.8 for c in cameras}, cameras=cameras, bump_table=table)
    with pytest.raises(AgentFileError, match=r"'bump_table.moves.camera0\+camera7' names camera7"):
        knowledge.check_cameras(cameras, "g.h5", "agent.json")
    table.moves.pop("camera0+camera7")
    knowledge.check_cameras(cameras, "g.h5", "agent.json")  # synchronous is a feature, no camera


def test_a_loop_of_links_and_a_graph_cut_short_are_named(tmp_path):
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    with pytest.raises(UsageError, match="--agent .*a: its symbolic links lead round in a loop"):
        named_path(str(tmp_path / "a"), "--agent", "agent file")
    with pytest.raises(GraphFileError, match="a symbolic link to no file"):
        load_graph(tmp_path / "a")
    whole = tmp_path / "whole.h5"
    with h5py.File(whole, "w") as f:
        f["q"] = np.zeros((2000, 7))
    cut = tmp_path / "cut.h5"
    cut.write_bytes(whole.read_bytes()[:4000])  # a copy that did not finish
    with pytest.raises(GraphFileError, match="cut short .*copy it again") as e:
        load_graph(cut)
    assert "open for writing" not in str(e.value)


def test_a_lock_file_too_long_to_make_is_not_said_to_be_held(tmp_path):
    lock = tmp_path / ("x" * 252 + ".h5.lock")
    with pytest.raises(RuntimeError) as e, hold_lock(lock, RuntimeError, "wait for it"):
        pass
    message = str(e.value)
    assert "File name too long" in message and "shorter name" in message
    assert "wait for it" not in message and f"({len(str(lock))} characters)" in message


def test_drake_and_yaml_errors_are_one_line_naming_where(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "cameras:\n  camera0:\n    X_PB:\n      translation: [1, 0, 1]\n"
        "      rotation: !Rpy { deg: [0, 90] }\n"
    )
    with pytest.raises(ScenarioError) as e:
        LoadScenario(str(bad))
    assert "\n" not in str(e.value)
    assert "!Rpy deg is [0, 90]; expected 3 numbers" in str(e.value) and "line 5" in str(e.value)
    with pytest.raises(ScenarioError) as e:
        LoadScenario("grasp", "table: {height: [1")
    assert "\n" not in str(e.value) and "at line 1, column 19" in str(e.value)


def test_a_usage_error_is_one_line_and_a_pointer_to_help(capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["experiment", "grasp", "--graph", "g.h5"])
    assert e.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        "pps-drake experiment grasp: error: the following arguments are required: --agent, "
        "--out (pps-drake experiment grasp --help lists its options)"
    ]


def test_an_interrupt_before_anything_finished_does_not_say_work_was_kept(tmp_path):
    out = tmp_path / "g.h5"
    assert "finished nothing yet" in _resume_hint("build-graph", str(out))
    (tmp_path / "g.h5.partial").write_bytes(b"")
    assert "add --resume" in _resume_hint("build-graph", str(out))
    run = tmp_path / "run"
    assert "finished nothing yet" in _resume_hint("experiment", str(run))
    run.mkdir()
    (run / "trials.jsonl").write_text("{}\n")
    assert "rerun the same command" in _resume_hint("experiment", str(run))
    assert "finished nothing yet" in _resume_hint("reproduce", str(tmp_path / "repro"))
    (tmp_path / "repro").mkdir()  # the running step's own work is kept there (a .partial)
    assert "finished steps are kept" in _resume_hint("reproduce", str(tmp_path / "repro"))
    assert _resume_hint("graph-info", None) == ""


# ------------------------------------------------------------ the eighth probe's findings
def test_a_path_up_out_of_a_missing_folder_and_an_output_through_a_link_are_refused(tmp_path):
    """``nosuch/../agent.json`` is missing when read and, once ``nosuch/`` is made, the
    user's agent.json when written: a learned agent was replaced by a new one. An output
    named through a link (``--plot p.png`` linked to a graph) would replace the file linked."""
    from pps_drake.commands.args import output_file

    (tmp_path / "agent.json").write_text("{}")
    with pytest.raises(UsageError, match="goes up .* out of .*nosuch, which does not exist"):
        named_path(str(tmp_path / "nosuch" / ".." / "agent.json"), "--agent", "agent file")
    assert named_path(str(tmp_path / "agent.json"), "--agent", "agent file")
    graph = tmp_path / "g.h5"
    graph.write_bytes(b"a graph")
    (tmp_path / "plot.png").symlink_to(graph)
    (tmp_path / "hard.png").hardlink_to(graph)
    for name in ("plot.png", "hard.png"):
        with pytest.raises(UsageError, match="is a link to another file"):
            output_file(str(tmp_path / name), "--plot", ".png")
    assert graph.read_bytes() == b"a graph"
    assert output_file(str(tmp_path / "plot.png"), "--out", links=True)  # build-graph's


def test_an_edited_model_file_changes_the_workcells_digest(tmp_path):
    """A log's header names its workcell by digest; a model file of the user's edited
    between two runs into one folder must change it, or one log mixes two workcells."""
    import shutil

    from pps_drake.experiments.run import _scenario_digest
    from pps_drake.workcell.models import models_dir

    model = tmp_path / "box.sdf"
    shutil.copy(models_dir() / "objects" / "red_block.sdf", model)
    text = (Path(__file__).parents[1] / "pps_drake/scenarios/reach.yaml").read_text()
    scenario_file = tmp_path / "my.yaml"
    scenario_file.write_text(text)
    override = f"objects: {{red_block: {{model: '{model}'}}}}"
    before = _scenario_digest(LoadScenario(str(scenario_file), override))
    assert _scenario_digest(LoadScenario(str(scenario_file), override)) == before
    model.write_text(model.read_text().replace("<mass>0.15</mass>", "<mass>15</mass>"))
    assert _scenario_digest(LoadScenario(str(scenario_file), override)) != before
    assert _scenario_digest(LoadScenario("grasp")) == "93afb0b108908cd1"  # the package's own


def test_a_graph_found_at_a_build_steps_output_must_be_the_steps():
    from pps_drake.reproduce.engines import _built_otherwise
    from pps_drake.run_plan import Step

    args = ("build-graph", "--scenario", "reach", "--seed", "1", "--kind", "learning")
    out = ("--out", "reach/seed1/learning.h5")
    step = Step(key="reach/seed1/learning.h5", paper="reach", seed=1, args=(*args, *out))
    assert _built_otherwise(step, {"kind": "learning", "seed": 1, "nodes": 9}) is None
    why = _built_otherwise(step, {"kind": "sampled", "seed": 0, "nodes": 3})
    assert "holds a sampled graph of seed 0, not the learning graph of seed 1" in why


def test_agent_keys_an_experiment_would_drop_and_sets_named_otherwise_are_refused():
    for change, words in (
        (lambda d: d["bump_table"].update(junk=1), "'bump_table.junk' is not a key"),
        (lambda d: d["naive_bayes"].update(junk=1), "'naive_bayes.junk' is not a key"),
        (lambda d: d["bump_table"]["moves"].update({"camera1+camera0": 2}), "'camera0+camera1'"),
        (lambda d: d["bump_table"]["moves"].update({"camera0+camera0": 2}), "named as 'camera0'"),
    ):
        with pytest.raises(AgentFileError, match=re.escape(words)):
            validate(_agent(change))


def test_pool_refuses_counts_and_rates_no_run_writes():
    from pps_drake.commands.pool import _check_counts

    def results(part):
        return {"metrics": {"reach": {"ground_truth": part, "perceived": None}}}

    _check_counts("a.json", results({"count": 3, "n": 4, "rate": 0.75}))
    for part, words in (
        ({"count": 3, "n": 4, "rate": 7}, "reach.ground_truth.rate = 7, not count / n = 0.75"),
        ({"count": 3, "n": 2**70, "rate": 3 / 2**70}, "counts 3 of"),
        ({"count": 5, "n": 4, "rate": 1.25}, "counts 5 of 4"),
        ({"count": True, "n": 4, "rate": 0.25}, "counts True of 4"),
    ):
        with pytest.raises(UsageError, match=re.escape(words)):
            _check_counts("a.json", results(part))


def test_scenario_values_drake_would_refuse_late_or_never_are_refused_by_key():
    for override, words in (
        ("image_noise: {seed: -1}", "'image_noise.seed' has value -1"),
        ("image_noise: {rgb_sigma: -3}", "'image_noise.rgb_sigma'"),
        ("image_noise: {depth_dropout: 2}", "'image_noise.depth_dropout'"),
        ("plant_config: {contact_model: bogus}", "'plant_config.contact_model'"),
        ("plant_config: {discrete_contact_approximation: bogus}", "discrete_contact_approx"),
        ("table_position: [50, 50]", "'table_position (x)' has value 50"),
        ("cameras: {camera0: {name: " + "c" * 250 + "}}", "cameras.camera0.name"),
    ):
        with pytest.raises(ScenarioError, match=re.escape(words)):
            LoadScenario("reach", override)


def test_a_camera_name_too_long_for_its_files_is_refused(tmp_path):
    text = (Path(__file__).parents[1] / "pps_drake/scenarios/reach.yaml").read_text()
    long = tmp_path / "long.yaml"
    long.write_text(text.replace("camera0", "c" * 250))
    with pytest.raises(ScenarioError, match="a name of 250 bytes; at most 200"):
        LoadScenario(str(long))


def test_an_image_opencv_cannot_write_raises_naming_the_file(tmp_path):
    from pps_drake.workcell.sim import _write_png

    with pytest.raises(OSError) as e:
        _write_png(tmp_path / ("c" * 260 + ".png"), np.zeros((4, 4, 3), np.uint8))
    assert e.value.errno == errno.ENAMETOOLONG and e.value.filename.endswith(".png")


def _cli(*args):
    import subprocess
    import sys

    command = [sys.executable, "-m", "pps_drake.cli", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=600)


def test_build_graph_refuses_k_with_a_radius(tmp_path):
    result = _cli(
        "build-graph", "--nodes", 3, "--k", 2, "--radius", 0.5, "--out", tmp_path / "g.h5"
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "--k 2 and --radius 0.5: a graph joins its nodes one way" in result.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_a_graph_built_with_no_edges_is_not_kept(tmp_path):
    out = tmp_path / "g.h5"
    result = _cli(
        "build-graph",
        "--nodes",
        3,
        "--radius",
        1e-9,
        "--swept",
        "hull",
        "--workers",
        1,
        "--out",
        out,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "have no edge between them" in result.stderr and "larger --radius" in result.stderr
    assert not out.exists()


def test_a_vast_value_is_shown_cut_short():
    """A YAML alias expanded a thousandfold was shown whole: a line of 322 KB."""
    with pytest.raises(ScenarioError) as e:
        LoadScenario("reach", "table_position: " + str(list(range(5000))))
    assert len(str(e.value)) < 400 and "characters)" in str(e.value)


def test_an_arm_start_past_the_robots_joint_limits_is_refused():
    """100 rad a joint was accepted; the limits are the robot model's own (its URDF)."""
    with pytest.raises(ScenarioError, match=r"'initial_arm_position \(left_e1\)' has value 3"):
        LoadScenario("reach", "initial_arm_position: [-0.1, -0.95, 0.13, 3.0, -0.03, 1.25, 0.0]")
    with pytest.raises(ScenarioError, match=r"-1.70168 to 1.70168 rad \(baxter.urdf\)"):
        LoadScenario("grasp", "initial_arm_position: [100, 0, 0, 1, 0, 1, 0]")

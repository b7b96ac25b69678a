"""The seventh probe's last findings (issue 45): impossible agent-file values, a loop of
symbolic links, a graph file cut short, a lock file whose name is too long, Drake's and
YAML's errors, argparse's usage block and a Ctrl-C before anything was finished. Each is
refused or said in one line that names the file, key or value; none runs a simulation."""

import json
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
        "pps-drake experiment grasp: error: the following arguments are required: --agent, --out",
        "(pps-drake experiment grasp --help lists its options)",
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
    assert _resume_hint("graph-info", None) == ""

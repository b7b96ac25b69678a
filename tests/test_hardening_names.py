"""Names and paths, and a second Ctrl-C (issue 45, classes 7 and 10), through the real
command line: a model path with a space or a non-ASCII letter works; a camera or object
name that cannot name a file or a graph entry, a scenario with no cameras, an object named
like the workcell's own models, an object model with a zero-size box or a mass that is not
positive, and a graph with no edges are each refused in one line naming the file and key
(exit code 2), with nothing written; a second Ctrl-C ends a command with workers at once.

Every command here but the last fails before any simulation or simulates 0.05 s."""

import os
import signal
import subprocess
import time

import numpy as np
import pytest
from test_cli_errors import _all_fail, _cli, _command

from pps_drake.agent.knowledge import Knowledge, save_knowledge
from pps_drake.graph.pps_graph import GraphInfo, PpsGraph
from pps_drake.graph.store import save_graph
from pps_drake.workcell.scenario import DumpScenario, LoadScenario, ObjectPlacement


def _brick(folder, name="brick.sdf", size="0.04 0.04 0.04", mass="0.1"):
    link = f'<link name="brick"><inertial><mass>{mass}</mass></inertial><collision name="c">'
    link += f"<geometry><box><size>{size}</size></box></geometry></collision></link>"
    path = folder / name
    path.write_text(f"<sdf version='1.9'><model name='m'>{link}</model></sdf>")
    return path


def _grasp_with(folder, name, objects=None, cameras=None):
    """The grasp workcell with ``objects`` and ``cameras`` in place of its own, as a file."""
    scenario = LoadScenario("grasp")
    if objects is not None:
        scenario.objects = objects
    if cameras is not None:
        scenario.cameras = cameras
    path = folder / name
    path.write_text(DumpScenario(scenario))
    return path


def test_a_model_path_with_a_space_and_a_non_ascii_letter_works(tmp_path):
    folder = tmp_path / "my models é"
    folder.mkdir()
    _brick(folder)
    scenario = _grasp_with(
        folder, "cell.yaml", {"brick": ObjectPlacement(x=0.7, y=0.4, model="brick.sdf")}
    )
    out = tmp_path / "out"
    result = _cli("sim", "--scenario", scenario, "--duration", 0.05, "--out", out)
    assert result.returncode == 0, result.stderr
    assert (out / "camera0_color.png").is_file()


def test_names_and_object_models_that_cannot_work_are_refused_where_the_scenario_loads(
    tmp_path,
):
    folder = tmp_path / "cells"
    folder.mkdir()
    camera = LoadScenario("grasp").cameras["camera0"]
    camera.name = "cam/2"
    at = {"x": 0.7, "y": 0.4}
    flat = _brick(folder, "flat.sdf", size="0.04 0 0.04")
    weightless = _brick(folder, "weightless.sdf", mass="0")
    negative = _brick(folder, "negative.sdf", mass="-0.2")
    files = {  # scenario file: the words its one-line error names
        _grasp_with(folder, "slash.yaml", cameras={"cam/2": camera}): [
            "'cameras.cam/2'",
            "letters",
        ],
        _grasp_with(folder, "blind.yaml", cameras={}): [
            "'cameras'",
            "no camera",
            "add at least one",
        ],
        _grasp_with(folder, "table.yaml", {"table": ObjectPlacement(**at)}): [
            "'objects.table'",
            "another name",
        ],
        _grasp_with(folder, "baxter.yaml", {"baxter": ObjectPlacement(**at)}): ["'objects.baxter'"],
        _grasp_with(folder, "room.yaml", {"room": ObjectPlacement(**at)}): ["'objects.room'"],
        _grasp_with(folder, "flat.yaml", {"b": ObjectPlacement(**at, model=flat.name)}): [
            "'objects.b.model'",
            flat,
            "<box> size is '0.04 0 0.04'",
            "positive",
        ],
        _grasp_with(
            folder, "weightless.yaml", {"b": ObjectPlacement(**at, model=weightless.name)}
        ): [
            "'objects.b.model'",
            weightless,
            "<mass> is '0'",
            "positive mass",
        ],
        _grasp_with(folder, "negative.yaml", {"b": ObjectPlacement(**at, model=negative.name)}): [
            "<mass> is '-0.2'"
        ],
    }
    out = tmp_path / "out"
    _all_fail(
        [
            (["sim", "--scenario", path, "--out", out], [path, *words])
            for path, words in files.items()
        ]
    )
    assert not out.exists()


def test_an_experiment_refuses_a_graph_with_no_edges(tmp_path):
    scenario = LoadScenario("reach")
    info = GraphInfo(kind="sampled", seed=1, scenario_yaml=DumpScenario(scenario))
    graph = tmp_path / "lonely.h5"
    q = np.tile(np.array(scenario.initial_arm_position), (2, 1))
    save_graph(PpsGraph(q=q, edges=np.zeros((0, 2), dtype=np.int64), cameras={}, info=info), graph)
    agent = tmp_path / "agent.json"
    cameras = sorted(scenario.cameras)
    save_knowledge(Knowledge(thresholds={c: 0.8 for c in cameras}, cameras=cameras), agent)
    before = agent.read_bytes()
    out = tmp_path / "out"
    _all_fail(
        [
            (
                ["experiment", "babble", "--graph", graph, "--agent", agent, "--out", out],
                [graph, "no edges", "more nodes"],
            )
        ]
    )
    assert not out.exists() and agent.read_bytes() == before


@pytest.mark.slow
def test_a_second_ctrl_c_ends_a_build_with_workers_at_once(tmp_path):
    """Ctrl-C twice, 0.5 s apart, at the terminal (the whole process group) while two
    workers render: the build ends within seconds, exit code 130, no worker left."""
    stderr = tmp_path / "stderr.txt"
    command = _command(
        [
            "build-graph", "--scenario", "reach", "--kind", "sampled", "--nodes", 30,
            "--seed", 1, "--workers", 2, "--out", tmp_path / "graph.h5",
        ]
    )  # fmt: skip
    with stderr.open("w") as err:
        process = subprocess.Popen(
            command, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True
        )
    try:
        deadline = time.monotonic() + 240
        while "swept regions" not in stderr.read_text() and time.monotonic() < deadline:
            assert process.poll() is None, stderr.read_text()
            time.sleep(0.2)
        time.sleep(3)  # the workers are busy with swept regions
        os.killpg(process.pid, signal.SIGINT)
        time.sleep(0.5)
        second = process.poll() is None  # else the first Ctrl-C alone has ended it
        if second:
            os.killpg(process.pid, signal.SIGINT)
        start = time.monotonic()
        assert process.wait(timeout=10) == 130, stderr.read_text()
        assert time.monotonic() - start < 10

        def alive():  # the build's session: its workers (and Python's resource tracker)
            found = subprocess.run(["pgrep", "-s", str(process.pid)], capture_output=True)
            return found.stdout.split()

        ends = time.monotonic() + 5
        while alive() and time.monotonic() < ends:
            time.sleep(0.2)
        assert not alive(), (alive(), stderr.read_text())
        said = "interrupted again" if second else "interrupted; finished work is kept"
        assert said in stderr.read_text()
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()

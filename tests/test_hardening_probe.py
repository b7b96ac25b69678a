"""Issue 45's ten classes probed again, with cases the issue does not list, through the real
command line: two reproduce runs or two builds (one through a link) of one folder or file;
a Naive Bayes model whose numbers overflow eq. 11 or whose features are not the graph's; a
steps.json of malformed steps; a replay whose record would replace the run's results or an
agent file; runs of two workcells under one --scenario name given to pool; an object model
of impossible inertia; a graph whose camera group was renamed; help into a full disk, a
FIFO or a device named as an output, a folder where a run writes a file, an empty scenario,
--workers beyond the machine; a practice log that is not the agent's; a Ctrl-C while
workers start, and a reproduce run's. Each refusal is one line (exit code 2) that names the
file, key or value and what to do, and leaves every file as it was.

Every command here fails before any simulation, or builds or runs a graph of three nodes,
but the two Ctrl-C tests (a build of 20 nodes, a reproduce run's first step), stopped
within seconds."""

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_cli_errors import _all_fail, _babble_log, _cli, _command, _fails, grasp_graph, tiny_graph

from pps_drake.files import hold_lock
from pps_drake.workcell.scenario import DumpScenario, LoadScenario, ObjectPlacement

__all__ = ["grasp_graph", "tiny_graph"]  # the fixtures, shared with test_cli_errors

AGENT = Path(__file__).parent / "data/reach_agent.json"  # thresholds, P(Bump | B), Naive Bayes
BUSY = "another pps-drake run"
pytestmark = pytest.mark.slow  # each runs the command line, a second or more


def _agent_with(path: Path, change) -> Path:
    """The stored reach agent with ``change(data)`` applied, written to ``path``."""
    data = json.loads(AGENT.read_text())
    change(data)
    path.write_text(json.dumps(data))
    return path


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


# ----------------------------------------------------------------- class 1: one run at a time
def test_a_reproduce_folder_and_a_graph_through_a_link_take_one_run_at_a_time(tmp_path):
    """A second reproduce into a folder in use would run its steps beside the first's, each
    refused by the step's own lock and recorded as failed, and rewrite steps.json and the
    report; a build through a link to a graph being built would make a checkpoint of its own
    and replace the link. Both are refused at once (the lock held here stands for the
    first run); a build through a dangling link writes where it points and keeps it."""
    out = tmp_path / "run"
    link, target = tmp_path / "link.h5", tmp_path / "target.h5"
    link.symlink_to(target.name)
    build = ["build-graph", "--nodes", 3, "--k", 2, "--swept", "hull", "--seed", 1]
    build += ["--workers", 1, "--out", link]
    with (
        hold_lock(out / ".lock", RuntimeError, "wait"),
        hold_lock(tmp_path / "target.h5.lock", RuntimeError, "wait"),
    ):
        _all_fail(
            [
                (["reproduce", "--quick", "--paper", "reach", "--out", out], [out, BUSY]),
                (build, [f"--out {link}", BUSY, "another --out"]),
            ]
        )
        assert sorted(p.name for p in out.iterdir()) == [".lock"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.h5"]
    built = _cli(*build)
    assert built.returncode == 0, built.stderr
    assert link.is_symlink() and os.readlink(link) == target.name and target.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.h5", "target.h5"]


# ----------------------------------------------------------------- class 3: steps.json
def test_reproduce_refuses_a_steps_file_of_malformed_steps(tmp_path):
    settings = {"papers": ["reach"], "seeds": [1], "scale": "quick"}
    step = "reach/seed1/learning.h5"
    entries = {  # the step's record: the words the refusal names
        "string": ("done", "is str 'done'"),
        "outcome": ({"outcome": "finished", "seconds": 1.0}, "outcome 'finished'"),
        "seconds": ({"outcome": "done", "seconds": "x"}, "seconds 'x'"),
        "graph": ({"outcome": "done", "seconds": 1.0, "graph": 5}, "graph 5"),
        "digest": ({"outcome": "done", "seconds": 1.0, "graph": {}}, "without its digest"),
    }
    cases = []
    for name, (entry, words) in entries.items():
        folder = tmp_path / name
        folder.mkdir()
        (folder / "steps.json").write_text(
            json.dumps({"settings": settings, "steps": {step: entry}})
        )
        command = ["reproduce", "--quick", "--paper", "reach", "--out", folder]
        cases.append((command, [folder / "steps.json", repr(step), words, "remove it"]))
    before = _files(tmp_path)
    _all_fail(cases)
    assert _files(tmp_path) == before  # no log, no step begun, no lock left


# ----------------------------------------------------------------- class 4: the agent file
def test_a_naive_bayes_model_that_overflows_or_is_not_the_graphs_is_refused(tiny_graph, tmp_path):  # noqa: F811
    """Means or variances near the largest float overflow eq. 11 into NaN, which plans as if
    every edge were sure to bump or not; so do variances below the fit's floor and a
    temperature near 0. A model of one camera's features in an agent file that names no
    cameras would meet the graph's three in the first trial's plan."""

    def model(part, row, column, value):
        return lambda data: data["naive_bayes"][part][row].__setitem__(column, value)

    def one_camera(data):
        data["cameras"] = []
        for part in ("mean", "var"):
            data["naive_bayes"][part] = [row[:7] for row in data["naive_bayes"][part]]

    agents = {  # file: (its change, the words its refusal names)
        "huge_mean.json": (model("mean", 0, 0, 1e308), ["'naive_bayes.mean[0][0]'", "1e+308"]),
        "huge_var.json": (model("var", 1, 3, 1e308), ["'naive_bayes.var[1][3]'", "1e+100"]),
        "tiny_var.json": (model("var", 0, 2, 1e-320), ["'naive_bayes.var[0][2]'", "1e-06"]),
        "cold.json": (
            lambda data: data["naive_bayes"].update(temperature=1e-300),
            ["'naive_bayes.temperature'", "from 1 to"],
        ),
        "one_camera.json": (
            one_camera,
            ["'naive_bayes.mean[0]'", "a list of 7", "expected 21", "tiny.h5"],
        ),
    }
    cases = []
    for name, (change, words) in agents.items():
        agent = _agent_with(tmp_path / name, change)
        command = ["experiment", "reach-avoid", "--graph", tiny_graph, "--agent", agent]
        out = tmp_path / f"out_{agent.stem}"
        cases.append(([*command, "--workers", 1, "--out", out], [agent, *words]))
    before = sorted(tmp_path.iterdir()), _files(tmp_path)
    _all_fail(cases)
    assert (sorted(tmp_path.iterdir()), _files(tmp_path)) == before  # no out_* folder


# ----------------------------------------------------------------- class 5: replay's record
def test_replay_never_writes_its_record_over_the_runs_results_or_an_agent_file(
    tiny_graph,  # noqa: F811
    tmp_path,
):
    out = tmp_path / "babble"
    _babble_log(tiny_graph, out, seed=1, edges=2)
    (out / "results.json").write_text('{"experiment": "babble"}')
    agent = tmp_path / "agent.json"
    agent.write_text(AGENT.read_text())
    replay = ["replay", out, "--trial", 0, "--graph", tiny_graph, "--html"]
    before = _files(tmp_path)
    _all_fail(
        [
            ([*replay, out / "results.html"], [out / "results.json", "another --html"]),
            ([*replay, tmp_path / "agent.html"], [agent, "not an earlier re-run's record"]),
        ]
    )
    assert _files(tmp_path) == before


# ----------------------------------------------------------------- class 6: pool
def test_pool_refuses_two_workcells_under_one_scenario_name(tmp_path):
    """Results name the workcell as --scenario was given; the logs' headers keep a digest of
    it, which pool compares."""
    from test_hardening_files import _results

    header = {"experiment": "reach-avoid", "seed": 1, "scenario": "a1a1a1a1"}
    a = _results(tmp_path / "a", 1, header=header, scenario="cell.yaml")
    b = _results(tmp_path / "b", 2, header=header | {"seed": 2, "scenario": "b2b2b2b2"})
    (tmp_path / "b" / "results.json").write_text(
        json.dumps(json.loads(b.read_text()) | {"scenario": "cell.yaml"})
    )
    c = _results(tmp_path / "c", 3, header=header | {"seed": 3}, scenario="cell.yaml")
    before = _files(tmp_path)
    refused, folder = _cli("pool", a, b), _cli("pool", a, tmp_path / "c")
    _fails(refused, tmp_path / "b" / "trials.jsonl", "workcell", "'cell.yaml'", "b2b2b2b2")
    _fails(folder, tmp_path / "c", "is a folder", c)
    pooled = _cli("pool", a, c)
    assert pooled.returncode == 0 and "2 runs" in pooled.stdout, pooled.stderr
    assert _files(tmp_path) == before


# ----------------------------------------------------------------- class 7: object models
def test_an_object_model_of_an_inertia_no_body_has_is_refused(tmp_path):
    """Drake warns of it and simulates another; named where the scenario is loaded."""

    def brick(name, inertia):
        moments = "".join(f"<{k}>{v}</{k}>" for k, v in inertia.items())
        link = f"<link name='b'><inertial><mass>0.1</mass><inertia>{moments}</inertia>"
        link += "</inertial><collision name='c'><geometry><box><size>0.04 0.04 0.04</size>"
        link += "</box></geometry></collision></link>"
        (tmp_path / name).write_text(f"<sdf version='1.9'><model name='m'>{link}</model></sdf>")
        scenario = LoadScenario("grasp")
        scenario.objects = {"brick": ObjectPlacement(x=0.7, y=0.4, model=name)}
        path = tmp_path / f"{name}.yaml"
        path.write_text(DumpScenario(scenario))
        return path

    negative = brick("negative.sdf", {"ixx": -1e-4, "iyy": 1e-4, "izz": 1e-4})
    flat = brick("flat.sdf", {"ixx": 1e-4, "iyy": 1e-4, "izz": 3e-4})  # izz > ixx + iyy
    out = tmp_path / "out"
    _all_fail(
        [
            (["sim", "--scenario", negative, "--out", out], [negative, "ixx -0.0001", "<inertia>"]),
            (["sim", "--scenario", flat, "--out", out], [flat, "izz 0.0003", "sum of the other"]),
        ]
    )
    assert not out.exists()
    fine = brick("fine.sdf", {"ixx": 1e-4, "iyy": 1e-4, "izz": 1e-4})
    result = _cli("sim", "--scenario", fine, "--duration", 0.05, "--out", out)
    assert result.returncode == 0, result.stderr


# ----------------------------------------------------------------- class 8: the graph's names
def test_a_graph_whose_camera_group_was_renamed_is_refused(tiny_graph, tmp_path):  # noqa: F811
    """The digest covers the percepts, not the names they are filed under."""
    import h5py

    renamed = tmp_path / "renamed.h5"
    shutil.copy(tiny_graph, renamed)
    with h5py.File(renamed, "a") as f:
        f["cameras"].move("camera2", "camera3")
    before = renamed.read_bytes()
    words = [renamed, "cameras/camera3", "camera0, camera1, camera2", "build it again"]
    babble = ["experiment", "babble", "--graph", renamed, "--agent", tmp_path / "agent.json"]
    _all_fail([(["graph-info", renamed], words), ([*babble, "--out", tmp_path / "out"], words)])
    assert renamed.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["renamed.h5"]


# ----------------------------------------------------------------- class 9: one line
@pytest.mark.parametrize("buffered", [False, True], ids=["unbuffered", "buffered"])
def test_help_and_output_into_a_full_disk_say_so_in_one_line(tiny_graph, buffered):  # noqa: F811
    """argparse ignores a --help it cannot write (exit 0); Python's own flush of a full
    stdout at exit says two more lines and exits 120."""
    env = dict(os.environ)
    env.pop("PYTHONUNBUFFERED", None)
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    for args in (["--help"], ["--version"], ["experiment", "babble", "--help"]):
        with open("/dev/full", "w") as full:
            result = subprocess.run(
                _command(args), stdout=full, stderr=subprocess.PIPE, text=True, env=env
            )
        assert result.returncode == 1, (args, result.stderr)
        assert (
            result.stderr == "pps-drake: error: cannot write the output: No space left on device\n"
        )
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            _command(["graph-info", tiny_graph]),
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
    assert result.returncode == 1 and result.stderr.count("\n") == 1, result.stderr
    assert "No space left on device" in result.stderr


def test_outputs_that_are_no_files_and_folders_where_files_go_are_refused(tiny_graph, tmp_path):  # noqa: F811
    """A FIFO named as an output would block the command for good (opened for writing, it
    waits for a reader); a device would be replaced by the atomic write. A folder where a
    run writes results.json would end the run, its trials done, in a traceback. Refused
    before anything runs."""
    fifo = tmp_path / "agent.fifo"
    os.mkfifo(fifo)
    graph_fifo = tmp_path / "graph.h5"
    os.mkfifo(graph_fifo)
    run = tmp_path / "run"
    (run / "results.json").mkdir(parents=True)
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing yet\n")
    babble = ["experiment", "babble", "--graph", tiny_graph, "--trials", 1]
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    _all_fail(
        [
            ([*babble, "--agent", fifo, "--out", tmp_path / "o1"], [fifo, "FIFO", "--agent"]),
            (
                [*babble, "--agent", "/dev/null", "--out", tmp_path / "o2"],
                ["/dev/null", "character device"],
            ),
            (
                ["build-graph", "--nodes", 3, "--k", 2, "--out", graph_fifo],
                [f"--out {graph_fifo}", "FIFO"],
            ),
            (
                [*babble, "--agent", tmp_path / "new.json", "--out", run],
                [f"--out {run}", "results.json is a folder", "move it away"],
            ),
            (["sim", "--scenario", empty, "--out", tmp_path / "o4"], [empty, "holds no keys"]),
        ]
    )
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_workers_beyond_the_machines_cores_are_cut_to_them(tmp_path):
    """Each worker holds a workcell (about 1.5 GB); the results are the same for any count."""
    cores = len(os.sched_getaffinity(0))
    out = tmp_path / "g.h5"
    result = _cli(
        "build-graph", "--nodes", 3, "--k", 2, "--swept", "hull", "--seed", 1,
        "--workers", 10**6, "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert f"--workers 1000000: this machine gives {cores} cores; running {cores}" in result.stderr
    assert out.is_file()


# ----------------------------------------------------------------- class 10: advice and Ctrl-C
def test_a_practice_log_that_is_not_the_agents_is_named(grasp_graph, tmp_path):  # noqa: F811
    """A practice log replaced by another, or cut short, lacks the grasps the agent file
    names; a practice folder that was moved is named with how to point the agent at it."""
    from pps_drake.agent.knowledge import Knowledge, save_knowledge
    from pps_drake.graph.store import load_graph

    digest = load_graph(grasp_graph).digest()
    header = {"experiment": "grasp-reach", "graph": digest, "seed": 1, "limit": 6}

    def practice(name, perceived):
        folder = tmp_path / name
        folder.mkdir()
        trial = {"trial": 0, "perceived_grasp": perceived, "plan": {"path": [0, 1], "n_f": 1}}
        lines = ({"header": header}, trial)
        (folder / "trials.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
        return folder

    ours, other = practice("practice", True), practice("other", False)
    skills = {"thresholds": {"camera0": 0.8}, "shift_thresholds": {"camera0": 2.0}}

    def agent(name, out, sources=(0,)):
        path = tmp_path / name
        practised = {"out": str(out), "sources": list(sources), "graph": digest}
        save_knowledge(Knowledge(cameras=["camera0"], grasp=skills | {"practice": practised}), path)
        return path

    beyond, replaced = agent("beyond.json", ours, [0, 5]), agent("replaced.json", other)
    moved = agent("moved.json", tmp_path / "gone")
    openness = ["experiment", "grasp-openness", "--graph", grasp_graph, "--workers", 1]
    cases = [
        (
            [*openness, "--agent", beyond, "--out", tmp_path / "o1"],
            [ours / "trials.jsonl", "trial 5", "'grasp.practice.sources'", "of 1 trials"],
        ),
        (
            [*openness, "--agent", replaced, "--out", tmp_path / "o2"],
            [other / "trials.jsonl", "trial 0", "not the practice the agent learned from"],
        ),
        (
            [*openness, "--agent", moved, "--out", tmp_path / "o3"],
            [tmp_path / "gone" / "trials.jsonl", "if its folder was moved", "grasp.practice.out"],
        ),
    ]
    before = _files(tmp_path)
    _all_fail(cases)
    assert _files(tmp_path) == before


def _quiet(stderr: str) -> list[str]:
    """stderr without its progress bars."""
    return [
        line
        for line in stderr.replace("\r", "\n").splitlines()
        if line.strip() and "it/s]" not in line and "s/item]" not in line and "item/s]" not in line
    ]


def test_a_ctrl_c_while_workers_start_ends_a_build_in_one_line(tmp_path):
    """Ctrl-C at the terminal (the whole process group) as the build's workers import their
    modules: the build ends in one line within seconds, no worker's traceback, and resumes."""
    out = tmp_path / "graph.h5"
    build = ["build-graph", "--nodes", 20, "--seed", 1, "--workers", 2, "--out", out]
    process = subprocess.Popen(
        _command(build), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        spawned = ["pgrep", "-f", "-P", str(process.pid), "multiprocessing.spawn"]
        while not subprocess.run(spawned, capture_output=True).stdout:  # a worker, starting
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(1)  # the worker imports its modules (Drake, SciPy) for seconds
        os.killpg(process.pid, signal.SIGINT)
        start = time.monotonic()
        _, err = process.communicate(timeout=30)
        assert time.monotonic() - start < 10
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, err
    assert _quiet(err) == [
        "pps-drake: interrupted; finished work is kept (add --resume to finish it)"
    ]


def test_an_interrupted_reproduce_says_that_it_resumes(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        _command(["reproduce", "--quick", "--paper", "reach", "--out", out]),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        log = out / "logs" / "reach_seed1_learning.h5.log"
        deadline = time.monotonic() + 120
        while not log.exists():
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(1)
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, err
    last = _quiet(err)[-1]
    assert (
        last == "pps-drake: interrupted; finished steps are kept (rerun the same command to resume)"
    )
    assert not (out / "steps.json").exists() or "failed" not in (out / "steps.json").read_text()


# --------------------------------------------- a fifth probe: cameras Drake refuses, repeated keys
def test_cameras_drake_cannot_make_and_agent_files_with_repeated_keys_are_refused(
    tiny_graph,  # noqa: F811
    tmp_path,
):
    """A 1-pixel image (Drake puts the optical centre inside it) and a depth range with
    z_near beyond z_far (Drake checks it for a colour-only camera too) are named before the
    build starts, leaving nothing; an agent file whose object repeats a key (JSON keeps the
    last) is refused and left as it was."""
    cases = []
    for name, override, words in (
        ("one_pixel.h5", "cameras: {camera0: {width: 1, height: 1}}", ["camera0.width", "2"]),
        ("far_near.h5", "cameras: {camera0: {z_near: 6.0}}", ["camera0.z_near", "z_near < z_far"]),
    ):
        out = tmp_path / name
        command = ["build-graph", "--nodes", 3, "--k", 2, "--swept", "hull", "--workers", 1]
        cases.append(([*command, "--set", override, "--out", out], words))
    text = AGENT.read_text().rstrip()
    assert text.endswith("}")
    repeated = tmp_path / "repeated.json"
    repeated.write_text(text[:-1] + ', "thresholds": {"camera0": 0.5}}')
    before = repeated.read_bytes()
    command = ["experiment", "reach", "--graph", tiny_graph, "--agent", repeated, "--trials", 1]
    cases.append(([*command, "--out", tmp_path / "out"], ["repeated.json", "'thresholds'"]))
    _all_fail(cases)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["repeated.json"]
    assert repeated.read_bytes() == before

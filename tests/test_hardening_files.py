"""Files that runs share, resume or reuse (issue 45, classes 3, 4 and 6), through the real
command line: an agent file whose values the agent could not have learned, runs of
different settings given to ``pool``, and a folder ``reproduce`` did not make. Each is
refused in one line naming the file, key or value and what to do (exit code 2), with
every file the user had left as it was.

Every command here fails before any simulation, or finishes from what is on disk."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from test_cli_errors import (  # noqa: F401  (tiny_graph, reach_agent: fixtures)
    _all_fail,
    _babble_log,
    _cli,
    _fails,
    reach_agent,
    tiny_graph,
)

from pps_drake.agent.knowledge import AgentFileError, Knowledge, load_knowledge, save_knowledge
from pps_drake.experiments.results import metric


def _standard_json(text: str):
    """``text`` parsed as standard JSON: NaN and Infinity, which Python's json writes by
    default, are refused."""

    def refuse(constant):
        raise ValueError(f"{constant} is not standard JSON")

    return json.loads(text, parse_constant=refuse)


# ----------------------------------------------------------------- class 4: agent files
def test_an_atomic_write_leaves_a_users_own_tmp_file_alone(tmp_path):
    """Files are written through a temporary file of a name no other file has; a user's
    ``NAME.tmp`` beside them (a graph, an agent, a report) is not written over or removed."""
    from pps_drake.files import write_atomically
    from pps_drake.graph.pps_graph import GraphInfo, PpsGraph
    from pps_drake.graph.store import load_graph, save_graph

    mine = {name: tmp_path / f"{name}.tmp" for name in ("agent.json", "g.h5")}
    for path in mine.values():
        path.write_text("the user's own")
    write_atomically(tmp_path / "agent.json", "{}")
    graph = PpsGraph(
        q=np.zeros((2, 7)), edges=np.array([[0, 1]]), cameras={},
        info=GraphInfo(kind="learning", seed=0, scenario_yaml="{}", settings={}),
    )  # fmt: skip
    save_graph(graph, tmp_path / "g.h5")
    assert load_graph(tmp_path / "g.h5").num_edges == 1
    assert all(path.read_text() == "the user's own" for path in mine.values())
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "agent.json",
        "agent.json.tmp",
        "g.h5",
        "g.h5.tmp",
    ]
    mode = os.stat(tmp_path / "agent.json").st_mode & 0o777
    assert mode == 0o666 & ~_umask()  # as any new file here, not mkstemp's 0600


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_an_agent_file_nested_past_any_agent_is_refused(tmp_path):
    agent = tmp_path / "deep.json"
    agent.write_text("[" * 200_000)
    with pytest.raises(AgentFileError, match="deep.json: nested deeper than any agent file"):
        load_knowledge(agent)


def test_a_steps_file_that_is_a_folder_or_nested_past_reading_is_refused(tmp_path):
    from pps_drake.reproduce.folder import ReproduceError, StepLog

    (tmp_path / "a" / "steps.json").mkdir(parents=True)
    with pytest.raises(ReproduceError, match="steps.json: is a folder"):
        StepLog.open(tmp_path / "a" / "steps.json", {})
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "steps.json").write_text("[" * 100_000)
    with pytest.raises(ReproduceError, match="not a readable steps file"):
        StepLog.open(tmp_path / "b" / "steps.json", {})


def test_a_users_file_where_a_lock_goes_is_neither_written_nor_removed(tmp_path):
    from pps_drake.files import hold_lock

    mine, stale = tmp_path / "agent.json.lock", tmp_path / "run" / ".lock"
    mine.write_text("my notes\n")
    with pytest.raises(RuntimeError, match=r"agent.json.lock is there and is no pps-drake lock"):
        with hold_lock(mine, RuntimeError, "wait"):
            pass
    assert mine.read_text() == "my notes\n"
    stale.parent.mkdir()
    stale.write_text("12345\n")  # a killed run's: taken, and removed after
    with hold_lock(stale, RuntimeError, "wait"):
        assert stale.read_text() == f"{os.getpid()}\n"
    assert not stale.exists()


def test_an_agent_file_of_two_names_is_refused(tmp_path):
    from pps_drake.agent.knowledge import check_writable

    agent = tmp_path / "agent.json"
    save_knowledge(Knowledge(), agent)
    os.link(agent, tmp_path / "again.json")
    for name in ("agent.json", "again.json"):
        with pytest.raises(AgentFileError, match=r"has 2 names \(hard links\)"):
            check_writable(tmp_path / name)
    (tmp_path / "link.json").symlink_to(tmp_path / "other.json")
    check_writable(tmp_path / "link.json")  # a symbolic link to no file yet: fine


def test_a_practice_source_listed_twice_is_refused(tmp_path):
    agent = tmp_path / "agent.json"
    practice = {"out": "practice", "graph": "g", "sources": [3, 7, 3]}
    agent.write_text(json.dumps(Knowledge().to_dict() | {"grasp": {"practice": practice}}))
    with pytest.raises(AgentFileError, match=r"'grasp.practice.sources\[2\]' = 3: expected a tri"):
        load_knowledge(agent)


def test_an_agent_file_key_no_experiment_writes_is_refused_not_dropped(tmp_path):
    agent = tmp_path / "agent.json"
    agent.write_text(json.dumps(Knowledge().to_dict() | {"thresholdz": {"camera0": 0.5}}))
    before = agent.read_text()
    with pytest.raises(AgentFileError, match=r"agent.json: key 'thresholdz' is not a key"):
        load_knowledge(agent)
    assert agent.read_text() == before


@pytest.mark.slow
def test_agent_files_with_values_no_agent_learns_are_refused_and_left_as_they_were(
    tiny_graph,  # noqa: F811  (the fixtures of test_cli_errors)
    reach_agent,  # noqa: F811
    tmp_path,
):
    data = json.loads(reach_agent.read_text())
    bumps = {"moves": {"camera0": 3, "{}": 5}, "bumps": {"camera0": 1, "{}": 0}}
    contents = {  # file: (its text, the words its one-line error names)
        "nan.json": (
            json.dumps(data | {"thresholds": data["thresholds"] | {"camera1": float("nan")}}),
            ["'thresholds.camera1'", "= nan", "expected a number in (0, 1]"],
        ),
        "infinity.json": (
            json.dumps(data | {"thresholds": data["thresholds"] | {"camera2": float("inf")}}),
            ["'thresholds.camera2'", "= inf", "(0, 1]"],
        ),
        "negative.json": (
            json.dumps(data | {"thresholds": data["thresholds"] | {"camera0": -0.5}}),
            ["'thresholds.camera0'", "= -0.5", "(0, 1]"],
        ),
        "above_one.json": (
            json.dumps(data | {"thresholds": data["thresholds"] | {"camera0": 1.5}}),
            ["'thresholds.camera0'", "= 1.5", "(0, 1]"],
        ),
        "negative_bumps.json": (
            json.dumps(data | {"bump_table": bumps | {"bumps": {"camera0": -1}}}),
            ["'bump_table.bumps.camera0'", "= -1", "a whole number from 0 to"],
        ),
        "more_bumps_than_moves.json": (
            json.dumps(data | {"p0": bumps | {"bumps": {"camera0": 4}}}),
            ["'p0.bumps.camera0'", "= 4", "at most", "p0.moves.camera0 = 3"],
        ),
        "bad_history.json": (
            json.dumps(data | {"history": [{"experiment": "babble", "seed": 1, "edges": "x"}]}),
            ["'history[0].edges'", "the string 'x'", "a whole number"],
        ),
    }
    cases = []
    for name, (text, words) in contents.items():
        (tmp_path / name).write_text(text)
        command = ["experiment", "reach", "--graph", tiny_graph, "--agent", tmp_path / name]
        cases.append(([*command, "--out", tmp_path / "out"], [tmp_path / name, *words]))
    assert "NaN" in contents["nan.json"][0] and "Infinity" in contents["infinity.json"][0]
    _all_fail(cases)
    for name, (text, _) in contents.items():
        assert (tmp_path / name).read_text() == text, name
    assert not (tmp_path / "out").exists()


def test_the_naive_bayes_model_and_the_grasp_skills_are_checked_by_what_they_hold(tmp_path):
    """The Naive Bayes numbers must be finite (variances positive); the grasp camera's a_c
    is an IOU like the reach cameras', but the practice's shift thresholds are centre
    shifts in scaled pixels: any finite value of 0 or more."""
    path = tmp_path / "agent.json"
    # eq. 10's seven features for the one camera the agent learned with
    model = {"mean": [[0.0, 1.0] + [0.0] * 5, [2.0, 3.0] + [0.0] * 5], "prior": 0.2}
    model["var"] = [[1.0] * 7, [1.0] * 7]
    grasp = {"thresholds": {"camera0": 0.8}, "shift_thresholds": {"camera0": 2.5}}
    knowledge = Knowledge.from_dict(
        Knowledge(cameras=["camera0"], grasp=grasp).to_dict() | {"naive_bayes": model}
    )
    save_knowledge(knowledge, path)
    assert load_knowledge(path).grasp["shift_thresholds"] == {"camera0": 2.5}
    good = knowledge.to_dict()
    bad = {
        "naive_bayes.mean[1][0]": good
        | {"naive_bayes": model | {"mean": [[0] * 7, [None] + [3] * 6]}},
        "naive_bayes.var[0][1]": good
        | {"naive_bayes": model | {"var": [[1, 0.0] + [1] * 5, [1] * 7]}},
        "naive_bayes.var[1]": good | {"naive_bayes": model | {"var": [[1] * 7, [1]]}},
        "naive_bayes.mean[0]": good | {"naive_bayes": model | {"mean": [[0, 1], [2, 3]]}},
        "naive_bayes.prior": good | {"naive_bayes": model | {"prior": float("nan")}},
        "grasp.thresholds.camera0": good | {"grasp": grasp | {"thresholds": {"camera0": 2.5}}},
        "grasp.shift_thresholds.camera0": good
        | {"grasp": grasp | {"shift_thresholds": {"camera0": -1.0}}},
        "grasp.wrist.smoothed_grasp_rate": good
        | {"grasp": grasp | {"wrist": {"offset": 0.5, "smoothed_grasp_rate": float("inf")}}},
    }
    for key, data in bad.items():
        with pytest.raises(AgentFileError, match=rf"^{re.escape(f'{path}: key {key!r} = ')}"):
            Knowledge.from_dict(data, path)


@pytest.mark.slow
def test_the_agent_file_is_written_as_standard_json_and_a_nan_never_reaches_it(
    tiny_graph,  # noqa: F811
    tmp_path,
):
    out, agent = tmp_path / "babble", tmp_path / "agent.json"
    _babble_log(tiny_graph, out, seed=1, edges=2)  # finished: the run only learns from it
    result = _cli(
        "experiment", "babble", "--graph", tiny_graph, "--agent", agent, "--seed", 1,
        "--trials", 2, "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert _standard_json(agent.read_text())["format"] == "pps_drake.agent"
    # An agent that learned a NaN is refused before the file is touched.
    before = agent.read_text()
    knowledge = load_knowledge(agent)
    knowledge.thresholds = {"camera0": float("nan")}
    with pytest.raises(AgentFileError, match=r"key 'thresholds.camera0' = nan: expected"):
        save_knowledge(knowledge, agent)
    assert agent.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.json", "babble"]


# ----------------------------------------------------------------- class 6: pool
def _results(folder, seed=1, count=30, n=50, header=None, **extra):
    """A reach-avoid results.json as Experiment 6 writes it, in ``folder``; ``header``:
    the trial log's header beside it."""
    data = {
        "experiment": "reach-avoid",
        "scenario": "reach",
        "graph": f"digest{seed}",
        "seed": seed,
        "trials": n,
        "graph_kind": "sampled",
        "paper_experiment": 6,
        "metrics": {
            "reach": metric(count, n, count, paper=0.9),
            "avoid": metric(count, n, count, paper=0.74),
        },
        "synchronous": True,
    } | extra
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "results.json"
    path.write_text(json.dumps(data))
    if header is not None:
        (folder / "trials.jsonl").write_text(json.dumps({"header": header}) + "\n")
    return path


def _steps_file(root, graphs):
    """A reproduce run's steps.json keeping each graph's summary: ``graphs`` maps a step key
    to (digest, swept)."""
    steps = {
        key: {
            "outcome": "done",
            "seconds": 1.0,
            "command": "pps-drake build-graph",
            "graph": {
                "kind": "sampled",
                "digest": digest,
                "settings": {"kind": "sampled", "nodes": 150, "swept": swept, "seed": seed},
            },
        }
        for seed, (key, (digest, swept)) in enumerate(graphs.items(), 1)
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "steps.json").write_text(json.dumps({"settings": {}, "steps": steps}))


def test_pool_refuses_runs_of_different_settings_naming_both_files_and_the_key(tmp_path):
    a = _results(tmp_path / "a", 1)
    cases = [  # (the other run, the words its refusal names besides both files)
        (_results(tmp_path / "nosync", 2, synchronous=False), ["synchronous False", "True"]),
        (_results(tmp_path / "scenario", 2, scenario="my.yaml"), ["scenario 'my.yaml'"]),
        (_results(tmp_path / "exp5", 2, paper_experiment=5), ["paper_experiment 5"]),
    ]
    extra = _results(tmp_path / "extra", 2)
    data = json.loads(extra.read_text())
    data["metrics"]["both"] = metric(20, 50, 20)
    extra.write_text(json.dumps(data))
    cases.append((extra, ["metric 'both'", "trial schemas"]))
    unjudged = _results(tmp_path / "unjudged", 2)
    data = json.loads(unjudged.read_text())
    data["metrics"]["avoid"] = metric(30, 50)  # not judged as perceived
    unjudged.write_text(json.dumps(data))
    cases.append((unjudged, ["metric 'avoid'", "judged as perceived", "trial schemas"]))
    cases.append((_results(tmp_path / "again", 1), ["seed 1"]))  # the same trials again
    impossible = _results(
        tmp_path / "impossible", 2, metrics={"reach": metric(13, 8), "avoid": metric(1, 8)}
    )
    before = {path: path.read_text() for path in [a, impossible, *(p for p, _ in cases)]}
    _all_fail(
        [(["pool", a, path], [path, a, *words]) for path, words in cases]
        + [(["pool", a, impossible], [impossible, "metrics.reach.ground_truth counts 13 of 8"])]
    )
    assert all(path.read_text() == text for path, text in before.items())
    # The same settings at other seeds pool.
    result = _cli("pool", a, _results(tmp_path / "b", 2, count=40), _results(tmp_path / "c", 3))
    assert result.returncode == 0, result.stderr
    assert "3 runs" in result.stdout and "100/150" in result.stdout
    # A seed that is no whole number, or that its log contradicts, is refused: the same
    # trials would pool as two seeds.
    texts = _results(tmp_path / "text", "1")
    header = {"experiment": "reach-avoid", "seed": 1}
    relabelled = _results(tmp_path / "relabelled", 7, header=header)
    _all_fail(
        [
            (["pool", a, texts], [texts, "key 'seed' = \"1\"", "a whole number"]),
            (["pool", a, relabelled], [relabelled, "key 'seed' = 7", "at seed 1", "edited"]),
        ]
    )
    # One workcell named two ways (by name, by its YAML file) pools; its digest decides.
    header = {"experiment": "reach-avoid", "seed": 4, "scenario": "cafe01"}
    named = _results(tmp_path / "named", 4, header=header)
    filed = _results(tmp_path / "filed", 5, header=header | {"seed": 5}, scenario="/x/reach.yaml")
    result = _cli("pool", named, filed)
    assert result.returncode == 0, result.stderr
    other = _results(tmp_path / "other", 6, header=header | {"seed": 6, "scenario": "beef02"})
    _all_fail([(["pool", named, other], [other.parent / "trials.jsonl", "workcell"])])


@pytest.mark.slow
def test_pool_refuses_graphs_of_other_settings_found_by_their_digest(tmp_path):
    """Results name their graph by digest: its settings come from the --graph file of the
    command that wrote them, or from the summary a reproduce run's steps.json keeps."""
    import h5py

    from pps_drake.graph.store import FORMAT

    # A reproduce run kept without its graphs: the hull graph's Experiment 6 and ours.
    run = tmp_path / "run"
    _steps_file(
        run,
        {"reach/seed1/sampled.h5": ("d1", "exact"), "reach/seed2/literal.h5": ("d2", "hull")},
    )
    exact = _results(run / "reach/seed1/exp6", 1, graph="d1")
    hull = _results(run / "reach/seed2/exp6_literal", 2, graph="d2")
    # A run whose graph file is where its command named it (relative to where it ran).
    graph = tmp_path / "graphs" / "hull3.h5"
    graph.parent.mkdir()
    with h5py.File(graph, "w") as f:
        f.attrs.update(format=FORMAT, complete=True, digest="d3")
        f.attrs["settings"] = json.dumps({"kind": "sampled", "nodes": 150, "swept": "hull"})
    command = ["pps-drake", "experiment", "reach-avoid", "--graph", "graphs/hull3.h5"]
    named = _results(tmp_path / "named", 3, graph="d3", provenance={"command": command})
    refusal = ["its graph's setting swept is 'hull'", "'exact'", "--mixed-graphs"]
    result = subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", "pool", exact, named],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    _fails(result, named, exact, *refusal)
    _fails(_cli("pool", exact, hull), hull, exact, *refusal)
    # Graphs of one setting pool (their seeds differ), and so do others when asked.
    assert _cli("pool", hull, named).returncode == 0
    asked = _cli("pool", exact, hull, "--mixed-graphs")
    assert asked.returncode == 0, asked.stderr
    # A run whose graph is found nowhere is pooled with a word that it was not compared.
    lost = _results(tmp_path / "lost", 4, graph="d4")
    result = _cli("pool", exact, lost)
    assert result.returncode == 0, result.stderr
    assert f"graph settings of {lost} are not found" in result.stderr


def test_pool_refuses_runs_whose_trials_were_made_another_way(tmp_path):
    header = {"experiment": "grasp-openness", "seed": 1, "repeats": 3, "replace": {"xy_m": 0.004}}
    a = _results(tmp_path / "a", 1, header=header)
    b = _results(tmp_path / "b", 2, header=header | {"seed": 2, "repeats": 5})
    _fails(_cli("pool", a, b), tmp_path / "b" / "trials.jsonl", "trial design repeats 5", "3")
    c = _results(tmp_path / "c", 3, header=header | {"seed": 3, "sources": [4, 9]})
    assert _cli("pool", a, c).returncode == 0  # which grasps it repeats is the seed's


# ----------------------------------------------------------------- class 3: reproduce
def _reproduce(out):
    """``reproduce --quick --paper reach`` into ``out``: a refusal is at once; a run that
    is not refused would take minutes, and is stopped."""
    command = [sys.executable, "-m", "pps_drake.cli", "reproduce", "--quick", "--paper", "reach"]
    return subprocess.run(
        [*command, "--out", str(out)], capture_output=True, text=True, timeout=120
    )


def _contents(folder):
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


@pytest.mark.parametrize(
    "files",
    [
        {"report.md": "# my own notes\n"},
        {"learning.h5": "not a graph"},
        {"reach/seed1/learning.h5": "someone else's graph"},
        {"reach/seed1/agent.json": '{"format": "pps_drake.agent"}'},
        # A step's log of another run's settings (seed 2) is not this run's either.
        {"logs/reach_seed2_learning.h5.log": "$ pps-drake build-graph\n"},
    ],
    ids=["report", "graph", "step-1-graph", "agent", "other-log"],
)
def test_reproduce_refuses_a_folder_it_did_not_make(tmp_path, files):
    out = tmp_path / "mine"
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    before = _contents(out)
    result = _reproduce(out)
    _fails(
        result, f"--out {out.resolve()}", next(iter(files)), "no steps.json", "empty or new --out"
    )
    assert _contents(out) == before
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == sorted(
        files
    )


def test_reproduce_adopts_an_empty_folder_or_one_it_began():
    """What a run writes before its first steps.json (a step's log as it starts, then a
    build's checkpoint), and a run whose steps.json was removed, are its own."""
    import tempfile
    from pathlib import Path

    from pps_drake.reproduce import QUICK, ReproduceError, check_adoptable, plan

    steps = plan(("reach",), [1], QUICK)
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        check_adoptable(out, steps)  # empty
        check_adoptable(out / "new", steps)  # not there yet
        (out / "logs").mkdir()
        (out / "logs" / "reach_seed1_learning.h5.log").write_text("$ pps-drake build-graph\n")
        (out / "logs" / "reach_seed1_learning.h5.seconds").write_text("31.0")
        (out / "reach" / "seed1").mkdir(parents=True)
        (out / "reach" / "seed1" / "learning.h5.partial").write_bytes(b"checkpoint")
        check_adoptable(out, steps)  # killed in step 1
        (out / "reach" / "seed1" / "learning.h5").write_bytes(b"built")
        (out / "reach" / "seed1" / "agent.json").write_text("{}")  # a babble began it
        with pytest.raises(ReproduceError, match="reach/seed1/agent.json"):
            check_adoptable(out, steps)
        (out / "logs" / "reach_seed1_exp2_babble.log").write_text("$ pps-drake experiment\n")
        (out / "reach" / "seed1" / "exp2_babble").mkdir()
        (out / "reach" / "seed1" / "agent_exp6.json").write_text("{}")  # a copy of it
        (out / "report.md").write_text("# pps_drake: both papers reproduced\n")
        check_adoptable(out, steps)  # a run whose steps.json was removed
        (out / "reach" / "seed1" / "notes.txt").write_text("mine")
        with pytest.raises(ReproduceError, match=r"holds reach/seed1/notes\.txt but no"):
            check_adoptable(out, steps)
        (out / "steps.json").write_text("{}")  # with a steps.json: StepLog.open's to judge
        check_adoptable(out, steps)


@pytest.mark.slow
def test_damaged_inputs_are_refused_in_one_line_and_left_as_they_were(tmp_path, tiny_graph):  # noqa: F811
    """Issue 45, class 9: a build checkpoint sqlite cannot read, a scenario that is not UTF-8
    or nested past any scenario, out-of-range numbers, a graph whose attributes are
    malformed or were edited."""
    import shutil

    import h5py

    partial = tmp_path / "g.h5.partial"
    partial.write_bytes(b"not a database" * 300)
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"\xff\xfeobjects: {}\n")
    deep = tmp_path / "deep.yaml"
    deep.write_text("objects: " + "[" * 5000 + "]" * 5000 + "\n")
    settings = tmp_path / "settings.h5"
    shutil.copy(tiny_graph, settings)
    with h5py.File(settings, "a") as f:
        f.attrs["settings"] = "[1, 2]"
    edited = tmp_path / "edited.h5"
    shutil.copy(tiny_graph, edited)
    with h5py.File(edited, "a") as f:
        f.attrs["scenario_yaml"] = str(f.attrs["scenario_yaml"]).replace("0.", "1.", 1)
    before = {p: p.read_bytes() for p in (partial, latin, deep, settings, edited)}
    g = tmp_path / "g.h5"
    _all_fail([
        (("build-graph", "--nodes", 3, "--k", 2, "--swept", "hull", "--out", g, "--resume"),
         [partial.name, "not a readable build checkpoint", "delete it"]),
        (("build-graph", "--scenario", latin, "--kind", "learning", "--out", tmp_path / "l.h5"),
         [latin.name, "UTF-8"]),
        (("build-graph", "--scenario", deep, "--kind", "learning", "--out", tmp_path / "d.h5"),
         [deep.name, "nested"]),
        (("build-graph", "--seed", 2**64, "--out", tmp_path / "s.h5"), ["--seed", str(2**64)]),
        (("build-graph", "--nodes", 10**30, "--out", tmp_path / "n.h5"), ["--nodes"]),
        (("graph-info", settings), [settings.name, "'settings'", "a JSON object"]),
        (("graph-info", edited), [edited.name, "attributes", "build it again"]),
    ])  # fmt: skip
    for path, content in before.items():
        assert path.read_bytes() == content, path
    assert not g.exists() and not (tmp_path / "l.h5").exists()


def test_output_into_a_closed_pipe_or_a_full_disk_ends_without_a_traceback(tiny_graph):  # noqa: F811
    import os

    command = [sys.executable, "-m", "pps_drake.cli", "graph-info", str(tiny_graph)]
    read, write = os.pipe()
    os.close(read)  # the reader has gone (``| head`` done): every write fails, EPIPE
    try:
        piped = subprocess.run(command, stdout=write, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write)
    assert piped.returncode == 1, piped.stderr
    assert "Traceback" not in piped.stderr and "BrokenPipe" not in piped.stderr, piped.stderr
    with open("/dev/full", "w") as full:
        result = subprocess.run(command, stdout=full, stderr=subprocess.PIPE, text=True)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert "No space left on device" in result.stderr


def test_reproduce_takes_no_step_output_its_steps_file_does_not_record(tmp_path):
    """Issue 45, fifth probe (D6): in a folder with a steps.json that records no step done, a
    user's ``learning.h5`` is not taken for a finished step 1, nor their ``agent.json``
    extended; once the steps file records the step done (or its log shows it began), the
    output is the run's."""
    from pps_drake.reproduce import QUICK, ReproduceError, check_adoptable, plan

    steps = plan(("reach",), [1], QUICK)
    (tmp_path / "steps.json").write_text('{"settings": {}, "steps": {}}')
    check_adoptable(tmp_path, steps)  # nothing but the steps file
    (tmp_path / "reach" / "seed1").mkdir(parents=True)
    (tmp_path / "reach" / "seed1" / "learning.h5").write_bytes(b"a user's graph")
    (tmp_path / "reach" / "seed1" / "notes.txt").write_text("mine, not a step's: left alone")
    with pytest.raises(ReproduceError, match=r"holds reach/seed1/learning\.h5, which no step"):
        check_adoptable(tmp_path, steps)
    check_adoptable(tmp_path, steps, frozenset({"reach/seed1/learning.h5"}))
    (tmp_path / "reach" / "seed1" / "agent.json").write_text("{}")
    with pytest.raises(ReproduceError, match=r"holds reach/seed1/agent\.json, which no step"):
        check_adoptable(tmp_path, steps, frozenset({"reach/seed1/learning.h5"}))
    check_adoptable(
        tmp_path, steps, frozenset({"reach/seed1/learning.h5", "reach/seed1/exp2_babble"})
    )


def test_reproduce_refuses_an_agent_file_replaced_after_the_step_that_wrote_it(tmp_path):
    """Issue 45, fifth probe (D5): steps.json keeps the SHA-256 of the agent file each step
    left; a later step that reads the file finds it replaced and says so, where it used to
    carry on with an agent the run did not make."""
    from pps_drake.reproduce import QUICK, StepLog, agent_changed, file_digest, plan

    steps = plan(("reach",), [1], QUICK)
    babble, reach = steps[1], steps[2]
    agent = tmp_path / "reach" / "seed1" / "agent.json"
    agent.parent.mkdir(parents=True)
    agent.write_text('{"made": "by the babble"}')
    log = StepLog.open(tmp_path / "steps.json", {})
    log.record(steps[0], "done", 1.0)
    log.record(babble, "done", 1.0, agent=file_digest(agent))
    assert agent_changed(reach, steps[:2], tmp_path, log) is None
    agent.write_text('{"made": "elsewhere"}')
    problem = agent_changed(reach, steps[:2], tmp_path, log)
    assert problem and problem.startswith("reach/seed1/agent.json has SHA-256")
    assert "not as step reach/seed1/exp2_babble left it" in problem
    agent.unlink()
    assert "reach/seed1/agent.json is gone" in agent_changed(reach, steps[:2], tmp_path, log)
    reloaded = StepLog.open(tmp_path / "steps.json", {})  # the digest is a valid record
    assert reloaded.data["steps"][babble.key]["agent"] == log.data["steps"][babble.key]["agent"]


def test_reproduce_names_a_babble_that_learned_no_threshold(tmp_path):
    """Issue 45, fifth probe (D4): a babble step done without a change threshold makes every
    reach step after it fail, and a rerun the same way; reproduce names it, so that its advice
    (another seed, or the papers' scale) can be acted on."""
    import json

    from pps_drake.reproduce import unlearned_thresholds

    babble = tmp_path / "reach" / "seed1" / "exp2_babble"
    babble.mkdir(parents=True)
    steps = {"reach/seed1/exp2_babble": {"outcome": "done"}, "reach/seed1/exp4_reach": {}}
    (babble / "results.json").write_text(json.dumps({"thresholds_not_learned": {"c0": "one"}}))
    assert unlearned_thresholds(tmp_path, steps) == ["reach/seed1/exp2_babble"]
    (babble / "results.json").write_text(json.dumps({"thresholds": {"c0": 0.9}}))
    assert unlearned_thresholds(tmp_path, steps) == []
    (babble / "results.json").write_text("{cut off")
    assert unlearned_thresholds(tmp_path, steps) == []


def test_a_graph_path_that_is_no_file_or_is_being_written_says_so(tmp_path):
    """Issue 45, fifth probe (lesser): ``/dev/null`` as a graph is not called missing, and
    an .h5 another process holds open for writing is not called truncated or foreign."""
    import subprocess
    import sys

    from pps_drake.graph.store import GraphFileError, load_graph

    with pytest.raises(GraphFileError, match="is not a regular file"):
        load_graph("/dev/null")
    with pytest.raises(GraphFileError, match="no such graph file"):
        load_graph(tmp_path / "none.h5")
    holder = subprocess.Popen(  # another process, as HDF5 locks a file per process
        [sys.executable, "-c", "import h5py, sys; f = h5py.File(sys.argv[1], 'w'); "
         "print('open', flush=True); sys.stdin.read()", str(tmp_path / "open.h5")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "open"
        with pytest.raises(GraphFileError, match="another process has it open for writing"):
            load_graph(tmp_path / "open.h5")
    finally:
        holder.communicate("")

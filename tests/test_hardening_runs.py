"""Runs that share, resume or reuse a folder lose nothing and mix nothing (issue 45, classes
1, 2, 5 and the grasp practice's folder of 10), through the real command line: a run folder
and an agent file take one run at a time (a second is refused at once, and a killed run
leaves no lock behind); a folder resumes only with what made it (experiment, seed, graph,
scenario, the agent it began with); --agent may not name the run's own files, and an agent
file that is a link is written through. A refusal is one line (exit code 2) and changes no
file the user had.

A run that must be met while it holds its locks is stopped (SIGSTOP) once its log is made,
so that the second command meets it whatever the machine's speed."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_cli_errors import _babble_log, _cli, _cli_all, _command, _fails, grasp_graph, tiny_graph

from pps_drake.agent.knowledge import load_knowledge
from pps_drake.workcell.scenario import DumpScenario, LoadScenario

__all__ = ["grasp_graph", "tiny_graph"]  # the fixtures, shared with test_cli_errors

AGENT = Path(__file__).parent / "data/reach_agent.json"  # thresholds, P(Bump | B), Naive Bayes
BUSY = "another pps-drake run"


def _start(*args, cwd=None) -> subprocess.Popen:
    return subprocess.Popen(
        _command(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd
    )


def _wait_for(path: Path, process: subprocess.Popen, timeout: float = 240) -> None:
    """Until ``path`` exists; the process must not have failed before it."""
    end = time.monotonic() + timeout
    while not path.exists():
        if process.poll() is not None:
            out, err = process.communicate()
            pytest.fail(f"ended ({process.returncode}) before {path} was made: {err}")
        assert time.monotonic() < end, f"{path} not made in {timeout} s"
        time.sleep(0.01)


def _kill(process: subprocess.Popen) -> None:
    """Killed, as by `kill -9` or a lost machine: nothing of it runs on exit."""
    process.kill()
    process.communicate(timeout=60)


def _files(folder: Path) -> dict[str, bytes]:
    """Every file of ``folder`` but the lock file, by name, with its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != ".lock"}


def _agent(path: Path, scale: float = 1.0) -> Path:
    """The stored reach agent, its change thresholds scaled by ``scale``: another agent."""
    data = json.loads(AGENT.read_text())
    data["thresholds"] = {c: a * scale for c, a in data["thresholds"].items()}
    path.write_text(json.dumps(data, indent=1, sort_keys=True))
    return path


def _records(log: Path) -> list[dict]:
    return [json.loads(line) for line in log.read_text().splitlines()[1:]]


# ----------------------------------------------------------------- class 1: locks
@pytest.mark.slow  # command-line runs of 10-25 s
def test_a_run_folder_and_an_agent_file_take_one_run_at_a_time(learning_graph_file, tmp_path):
    """Two identical babbles into one --out, or two experiments extending one --agent (the
    second through a link to it), would interleave their trials or lose one's learning: the
    second is refused at once. The first, killed, leaves no lock: the same command resumes.
    Resumed under another --scenario, the folder is refused (class 2)."""
    agent, link, out = tmp_path / "agent.json", tmp_path / "link.json", tmp_path / "conc"
    link.symlink_to(agent.name)  # dangling until the first run writes the agent
    babble = ["experiment", "babble", "--graph", learning_graph_file, "--seed", 1]
    command = [*babble, "--agent", agent, "--trials", 3, "--out", out]
    first = _start(*command)
    try:
        _wait_for(out / "trials.jsonl", first)
        first.send_signal(signal.SIGSTOP)  # it holds both locks, its log begun
        same, shared = _cli_all(
            command, [*babble, "--agent", link, "--trials", 3, "--out", tmp_path / "other"]
        )
        _fails(same, f"--out {out}", BUSY, "another --out")
        _fails(shared, f"--agent {link}", BUSY, "another --agent")
        assert not (tmp_path / "other").exists() and not agent.exists()
        assert len((out / "trials.jsonl").read_text().splitlines()) == 1  # its header alone
    finally:
        first.send_signal(signal.SIGCONT)
        _kill(first)
    again = _cli(*command)
    assert again.returncode == 0, again.stderr
    assert [r["trial"] for r in _records(out / "trials.jsonl")] == [0, 1, 2]
    assert json.loads((out / "results.json").read_text())["trials"] == 3
    assert not (out / ".lock").exists() and not (tmp_path / "agent.json.lock").exists()
    assert load_knowledge(link).history[-1]["edges"] == 3

    # The folder was made in the reach scenario: a workcell of other objects is another run.
    fewer = LoadScenario("reach")
    fewer.objects.pop(list(fewer.objects)[-1])
    scenario = tmp_path / "fewer.yaml"
    scenario.write_text(DumpScenario(fewer))
    before, learned = _files(out), agent.read_text()
    other = _cli(*command, "--scenario", scenario)
    _fails(other, str(out / "trials.jsonl"), "scenario", "--scenario", "another --out")
    assert _files(out) == before and agent.read_text() == learned


@pytest.mark.slow  # command-line runs of 10-25 s
def test_a_graph_being_built_takes_no_second_build(tmp_path):
    """A second build-graph of an --out being built, and its --resume, are refused at once
    (the --resume would have broken the first); the first finishes its file."""
    out = tmp_path / "g.h5"
    build = ["build-graph", "--nodes", 30, "--k", 2, "--swept", "hull", "--seed", 1]
    build += ["--workers", 1, "--out", out]
    first = _start(*build)
    partial = out.with_name("g.h5.partial")
    try:
        _wait_for(partial, first)
        first.send_signal(signal.SIGSTOP)
        held = partial.read_bytes()
        second, resume = _cli_all(build, [*build, "--resume"])
        for result in (second, resume):
            _fails(result, f"--out {out}", BUSY, "another --out")
        assert partial.read_bytes() == held
    finally:
        first.send_signal(signal.SIGCONT)
    _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.h5"]  # no lock, no checkpoint
    info = _cli("graph-info", out, "--json")
    assert info.returncode == 0 and json.loads(info.stdout)["nodes"] == 30, info.stderr


# ----------------------------------------------------------------- class 2: identity
@pytest.mark.slow  # command-line runs of 10-25 s
def test_reach_resumes_only_with_the_agent_it_began_with(learning_graph_file, tmp_path):
    """A reach folder holds the agent it began with (agent_before.json): given another
    --agent, it is refused, and the other agent is never overwritten with the old one; the
    agent the run left resumes it (the same command again)."""
    a, b = _agent(tmp_path / "a.json"), _agent(tmp_path / "b.json", 0.99)
    out = tmp_path / "reach"
    reach = ["experiment", "reach", "--graph", learning_graph_file, "--trials", 1, "--seed", 1]
    first = _cli(*reach, "--agent", a, "--out", out)
    assert first.returncode == 0, first.stderr
    log = (out / "trials.jsonl").read_text()
    again = _cli(*reach, "--agent", a, "--out", out)  # a is now the agent the run left
    assert again.returncode == 0, again.stderr
    assert (out / "trials.jsonl").read_text() == log
    finished, other = _files(out), b.read_bytes()
    refused = _cli(*reach, "--agent", b, "--out", out)
    _fails(refused, str(out / "trials.jsonl"), "agent", "--agent it began with", "another --out")
    assert b.read_bytes() == other and _files(out) == finished
    # Only the snapshot of the agent it began with is left: still not this agent's folder.
    (out / "trials.jsonl").unlink()
    (out / "results.json").unlink()
    left = _files(out)
    refused = _cli(*reach, "--agent", b, "--out", out)
    _fails(refused, str(out / "agent_before.json"), "a copy of agent_before.json", "another --out")
    assert b.read_bytes() == other and _files(out) == left  # no new log either


def test_reach_avoid_resumes_only_with_the_agent_it_began_with(learning_graph_file, tmp_path):
    a, b = _agent(tmp_path / "a.json"), _agent(tmp_path / "b.json", 0.99)
    out = tmp_path / "avoid"
    avoid = ["experiment", "reach-avoid", "--graph", learning_graph_file, "--trials", 1]
    avoid += ["--seed", 1, "--workers", 1, "--out", out]
    first = _start(*avoid, "--agent", a)
    try:
        _wait_for(out / "agent_before.json", first)
    finally:
        _kill(first)  # interrupted: its lock goes with it
    begun, other = _files(out), b.read_bytes()
    refused = _cli(*avoid, "--agent", b)
    _fails(refused, str(out / "trials.jsonl"), "agent", "--agent it began with", "another --out")
    assert b.read_bytes() == other and _files(out) == begun


@pytest.mark.slow  # command-line runs of 10-25 s
def test_grasp_openness_resumes_only_at_its_seed_and_in_its_practices_graph(grasp_graph, tmp_path):
    """The practice's folder is stored as an absolute path (grasp-openness finds its log from
    any working folder, class 10); Experiment 1's folder resumes only at its --seed; and the
    practice's trajectories are refused in another --graph."""
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    practice = _cli_in(
        first, "experiment", "grasp-reach", "--graph", grasp_graph, "--agent", "agent.json",
        "--trials", 1, "--workers", 1, "--seed", 1, "--out", "practice",
    )  # fmt: skip
    assert practice.returncode == 0, practice.stderr
    agent = first / "agent.json"
    data = json.loads(agent.read_text())
    stored = data["grasp"]["practice"]["out"]
    assert Path(stored).is_absolute() and Path(stored).resolve() == (first / "practice").resolve()
    data["grasp"]["practice"]["sources"] = []  # whatever it met: none to repeat, at once
    agent.write_text(json.dumps(data, indent=1, sort_keys=True))
    openness = ["experiment", "grasp-openness", "--graph", grasp_graph, "--workers", 1]
    found = _cli_in(second, *openness, "--agent", agent, "--seed", 1, "--out", "exp1")
    assert "is missing" not in found.stderr  # found from another folder
    _fails(found, stored, "perceived no grasp")
    assert not (second / "exp1").exists()

    # One practice trial taken for a grasp, so that Experiment 1 has one to repeat.
    log = first / "practice" / "trials.jsonl"
    header, record = log.read_text().splitlines()[:2]
    record = json.loads(record) | {
        "perceived_grasp": True,
        "plan": {"path": [0, 1], "n_f": 1, "q_final": None},
    }
    log.write_text(f"{header}\n{json.dumps(record)}\n")
    data["grasp"]["practice"]["sources"] = [0]
    agent.write_text(json.dumps(data, indent=1, sort_keys=True))
    out = tmp_path / "exp1"
    begun = _start(*openness, "--agent", agent, "--seed", 1, "--out", out)
    try:
        _wait_for(out / "trials.jsonl", begun)
    finally:
        _kill(begun)
    kept, learned = _files(out), agent.read_bytes()
    reseeded = _cli(*openness, "--agent", agent, "--seed", 5, "--out", out)
    _fails(reseeded, str(out / "trials.jsonl"), "seed 1, not 5", "--seed", "another --out")
    assert _files(out) == kept and agent.read_bytes() == learned

    other_graph = tmp_path / "other.h5"
    built = _cli(
        "build-graph", "--scenario", "grasp", "--nodes", 3, "--k", 2, "--seed", 4,
        "--workers", 1, "--out", other_graph,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    elsewhere = tmp_path / "exp1_elsewhere"
    moved = _cli(
        "experiment", "grasp-openness", "--graph", other_graph, "--workers", 1,
        "--agent", agent, "--seed", 1, "--out", elsewhere,
    )  # fmt: skip
    _fails(moved, str(agent), "'grasp.practice.graph'", f"--graph {other_graph}")
    assert not elsewhere.exists() and agent.read_bytes() == learned


def _cli_in(cwd: Path, *args):
    return subprocess.run(_command(args), capture_output=True, text=True, timeout=300, cwd=cwd)


# ----------------------------------------------------------------- class 5: the agent file
@pytest.mark.slow  # command-line runs of about 10 s
def test_the_agent_may_not_be_one_of_the_runs_own_files(tiny_graph, tmp_path):
    out = tmp_path / "babble"
    _babble_log(tiny_graph, out, seed=1, edges=2)
    babble = ["experiment", "babble", "--graph", tiny_graph, "--seed", 1, "--trials", 2]
    done = _cli(*babble, "--agent", tmp_path / "agent.json", "--out", out)  # from the log
    assert done.returncode == 0, done.stderr
    (tmp_path / "to_log.json").symlink_to(out / "trials.jsonl")
    before, outside = _files(out), sorted(p.name for p in tmp_path.iterdir())
    own = ["trials.jsonl", "results.json", "fig5_thresholds.png", "rerun_0.json", ".lock"]
    cases = [([*babble, "--agent", out / name, "--out", out], [out / name, name]) for name in own]
    cases.append(([*babble, "--agent", tmp_path / "to_log.json", "--out", out], ["trials.jsonl"]))
    for result, (_, words) in zip(_cli_all(*(c for c, _ in cases)), cases, strict=True):
        _fails(result, *words, f"--out {out}", "outside the run's folder")
    assert _files(out) == before and sorted(p.name for p in tmp_path.iterdir()) == outside
    assert (tmp_path / "to_log.json").is_symlink()
    # Another run's files, named from a run of its own: its record, not an agent file.
    other = tmp_path / "other"
    result = _cli(*babble, "--agent", out / "agent_before.json", "--out", other)
    _fails(result, out / "agent_before.json", f"of the run in {out}", "copy it")
    assert _files(out) == before and not other.exists()


@pytest.mark.slow  # command-line runs of 10-25 s
def test_an_agent_file_that_is_a_link_is_written_through(tiny_graph, tmp_path):
    """The link is kept and its target updated, the first time (no target yet) and after."""
    shared = tmp_path / "shared"
    shared.mkdir()
    link = tmp_path / "agent.json"
    link.symlink_to(shared / "agent.json")
    babble = ["experiment", "babble", "--graph", tiny_graph, "--agent", link]
    for seed in (1, 2):
        out = tmp_path / f"babble{seed}"
        _babble_log(tiny_graph, out, seed=seed, edges=2)
        result = _cli(*babble, "--seed", seed, "--trials", 2, "--out", out)
        assert result.returncode == 0, result.stderr
        assert link.is_symlink() and os.readlink(link) == str(shared / "agent.json")
        history = load_knowledge(shared / "agent.json").history
        assert [h["seed"] for h in history] == [1, 2][:seed]
    assert sorted(p.name for p in shared.iterdir()) == ["agent.json"]  # no lock, no .tmp

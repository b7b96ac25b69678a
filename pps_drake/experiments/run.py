"""Runs an experiment by name against a graph file and an agent file."""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
from pathlib import Path

from pps_drake.agent.knowledge import (
    LEARNED_BY,
    AgentFileError,
    Knowledge,
    load_knowledge,
    save_knowledge,
)
from pps_drake.experiments.results import (
    ExperimentError,
    Identity,
    agent_digest,
    write_json,
)
from pps_drake.files import hold_lock
from pps_drake.graph.store import load_graph
from pps_drake.workcell.scenario import (
    DumpScenario,
    LoadScenario,
    LoadScenarioText,
    Scenario,
    with_objects,
)
from pps_drake.workcell.scenario_checks import changed_keys

log = logging.getLogger(__name__)

DEFAULT_TRIALS = {"babble": 72, "reach": 100, "reach-avoid": 25}


def _check_scenario(scenario: Scenario, name: str, graph, graph_path) -> None:
    """The graph was built in ``scenario`` (named ``name``), its objects aside."""
    wanted = with_objects(scenario, {})
    built = LoadScenarioText(graph.info.scenario_yaml, source=f"{graph_path} scenario")
    built.objects = {}
    if DumpScenario(wanted) != DumpScenario(built):
        differ = "; ".join(
            f"'{key}' is {here!r} here, {there!r} in the graph"
            for key, here, there in changed_keys(DumpScenario(wanted), DumpScenario(built), "")
        )
        raise AgentFileError(
            f"{graph_path} was built for another scenario than {name!r} ({differ}); pass a "
            "scenario YAML holding the graph's own settings as --scenario (a graph built "
            "with --set has them in no built-in scenario), or build the graph in this one"
        )


GRASP_EXPERIMENTS = ("grasp-reach", "grasp-openness", "grasp-wrist", "grasp", "grasp-place")


def _check_graph_serves(name: str, graph, graph_path) -> None:
    """The reach paper's experiments plan with the swept regions of the graph's edges; the
    grasp paper's with a depth camera's node percepts. Refused before the first trial."""
    cameras = sorted(graph.cameras)
    if name in GRASP_EXPERIMENTS:
        if not any(p.hand_centre is not None for p in graph.cameras.values()):
            raise ExperimentError(
                f"{graph_path}: {name} plans from a depth camera's node percepts, and the "
                f"graph's cameras {cameras} have no depth; build it in a scenario with a "
                "depth camera (--scenario grasp)"
            )
    elif not any(p.swept is not None for p in graph.cameras.values()):
        raise ExperimentError(
            f"{graph_path}: {name} plans with the swept regions of the graph's edges, and this "
            f"graph was built without them (swept {graph.info.settings.get('swept')!r}); "
            "build it with --swept exact or hull"
        )


def _run_grasp(
    name,
    scenario,
    scenario_name,
    graph,
    graph_path,
    knowledge,
    agent_path,
    trials,
    seed,
    out,
    workers,
    method,
    identity,
):
    from pps_drake.agent.methods import BY_NAME, GRASP_METHODS
    from pps_drake.experiments import grasp, grasp_repeats

    if name == "grasp-reach":
        return grasp.run_practice(
            graph, graph_path, knowledge, trials, seed, out, scenario, scenario_name, workers,
            identity,
        )  # fmt: skip
    knowledge.require("grasp_practice", name, agent_path)
    if name == "grasp-openness":
        _check_practice_graph(knowledge, agent_path, graph, graph_path)
        return grasp_repeats.run_openness(
            graph, graph_path, knowledge, seed, out, scenario, scenario_name, workers, identity
        )
    knowledge.require("grasp_opening", name, agent_path)
    if name == "grasp-wrist":
        return grasp_repeats.run_wrist_practice(
            graph, graph_path, knowledge, trials, seed, out, scenario, scenario_name, workers,
            identity,
        )  # fmt: skip
    if name == "grasp-place":
        from pps_drake.experiments import grasp_place

        return grasp_place.run_place(
            graph, graph_path, knowledge, trials, seed, out, scenario, scenario_name, workers,
            identity,
        )  # fmt: skip
    if method == "all":  # every method the agent can make: wrist once it has practised
        methods = tuple(m.name for m in GRASP_METHODS if not m.needs or knowledge.has(m.needs))
        for m in GRASP_METHODS:
            if m.name not in methods:
                log.warning(
                    "grasp: the %s method is left out until `experiment %s` has run",
                    m.name,
                    LEARNED_BY[m.needs],
                )
    else:
        if BY_NAME[method].needs:
            knowledge.require(BY_NAME[method].needs, name, agent_path)
        methods = (method,)
    return grasp.run_methods(
        graph, graph_path, knowledge, trials, seed, out, scenario, scenario_name, workers,
        methods, identity,
    )  # fmt: skip


def _check_practice_graph(knowledge: Knowledge, agent_path, graph, graph_path) -> None:
    """grasp-openness repeats the practice's trajectories, paths of the practice's graph's
    nodes: in another graph they are other moves. Refused before anything is written."""
    practised = knowledge.grasp["practice"].get("graph")
    digest = graph.digest()
    if practised != digest:
        raise AgentFileError(
            f"{agent_path}: key 'grasp.practice.graph' is {practised!r}, but --graph "
            f"{graph_path} is {digest!r}: the agent practised in another graph, whose "
            "trajectories grasp-openness repeats; pass that graph as --graph, or practise "
            "in this one (`pps-drake experiment grasp-reach`)"
        )


# The files a run writes into its --out (besides figures, *.png; atomic writes' *.tmp; and
# re-runs' rerun_N.json): --agent may name none of them.
RUN_FILES = ("trials.jsonl", "results.json", "agent_before.json", ".lock")


def _run_writes(name: str) -> bool:
    return (
        name in RUN_FILES
        or name.endswith((".png", ".tmp"))
        or re.fullmatch(r"rerun_\d+\.json", name) is not None
    )


def _check_agent_outside_run(agent_path: Path, out: Path) -> None:
    """Refuses an --agent that names one of the files the run writes in --out (its log, its
    results, ...), or such a file of another run's folder (one holding a trials.jsonl): the
    run would write over the one with the other."""
    agent = Path(os.path.realpath(agent_path))
    if agent.parent == Path(os.path.realpath(out)) and _run_writes(agent.name):
        raise ExperimentError(
            f"--agent {agent_path} is {agent.name} of --out {out}, a file the run writes "
            "there; name an agent file outside the run's folder (e.g. "
            f"{Path(out).parent / 'agent.json'})"
        )
    if agent.name in RUN_FILES and (agent.parent / "trials.jsonl").is_file():
        raise ExperimentError(
            f"--agent {agent_path} is {agent.name} of the run in {agent.parent}, that run's "
            "record (agent_before.json: the agent it began with), which this run would write "
            f"over; copy it to an agent file of your own (e.g. {Path(out).parent / 'agent.json'})"
            " and name that"
        )


def _check_run_files(out: Path) -> None:
    """Refuses an --out holding a folder where the run writes a file (results.json, a
    figure, ...): the run would end, its trials done, unable to write it."""
    if not out.is_dir():
        return
    for entry in sorted(out.iterdir()):
        if entry.name != "trials.jsonl" and _run_writes(entry.name) and entry.is_dir():
            raise ExperimentError(
                f"--out {out}: {entry.name} is a folder, where the run writes a file of that "
                "name; move it away, or use another --out"
            )


def _locks(out: Path, agent_path: Path | None) -> contextlib.ExitStack:
    """Holds the run folder's lock (``DIR/.lock``) and the agent file's (``AGENT.lock``,
    beside the file a link names), so that a second run into either is refused at once
    rather than mixing its trials into the log or its learning into the agent."""
    stack = contextlib.ExitStack()
    with stack:
        stack.enter_context(
            hold_lock(
                Path(out) / ".lock",
                lambda why: ExperimentError(f"--out {out}: {why}"),
                "wait for that run to end, or use another --out",
            )
        )
        if agent_path is not None:
            agent = Path(os.path.realpath(agent_path))
            stack.enter_context(
                hold_lock(
                    agent.with_name(agent.name + ".lock"),
                    lambda why: ExperimentError(f"--agent {agent_path}: {why}"),
                    "wait for that run to end, or use another --agent file",
                )
            )
        return stack.pop_all()


def _scenario_digest(scenario: Scenario) -> str:
    """The workcell's identity in a log's header: its YAML and the bytes of every model
    file of the user's it names (``file://``), so that a model edited between two runs into
    one folder is told apart (the package's own models are its code)."""
    from pps_drake.workcell.models import resolve_model_url

    digest = hashlib.sha256(DumpScenario(scenario).encode())
    urls = [scenario.robot_model, scenario.table_model, scenario.room_model]
    urls += [placement.model for placement in scenario.objects.values()]
    for url in sorted({u for u in urls if u.startswith("file://")}):
        try:
            digest.update(hashlib.sha256(resolve_model_url(url).read_bytes()).digest())
        except OSError:
            pass  # the workcell refuses a model it cannot read, naming it
    return digest.hexdigest()[:16]


def _agent_left(out: Path) -> str | None:
    """The agent this folder's run left behind (results.json's ``agent.left``), if any."""
    try:
        left = json.loads((Path(out) / "results.json").read_text())["agent"]["left"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return left if isinstance(left, str) else None


def _record_agent(out: Path, began: str, agent_path) -> None:
    """Adds to results.json the agent the run began with and the one it left (the agent file
    read back as the next run reads it): given again, the latter resumes this folder too."""
    path = Path(out) / "results.json"
    left = agent_digest(load_knowledge(agent_path).to_dict())
    results = json.loads(path.read_text())
    results["agent"] = {"began_with": began, "left": left}
    write_json(path, results)


def run_experiment(
    name,
    scenario_name,
    graph_path,
    agent_path,
    trials,
    seed,
    out: Path,
    rerun: int | None = None,
    workers: int = 1,
    method: str = "all",
    synchronous: bool = True,
) -> list[str]:
    """Runs experiment ``name`` into the folder ``out``, reading and extending the agent
    file ``agent_path``; both are locked while it runs (a re-run of one trial locks the
    folder only, and leaves the agent file as it was). ``scenario_name``: the built-in name
    or YAML file of the workcell (``--scenario``), loaded here once: the experiments and
    their workers receive the ``Scenario``, and the results record the name."""
    if trials is not None and trials < 1:
        raise ExperimentError(f"--trials {trials}: expected at least 1")
    if trials is not None and name == "grasp-openness":
        raise ExperimentError(
            "--trials does not apply to grasp-openness: it repeats each of the practice's "
            "grasps at every opening"
        )
    if not synchronous and name != "reach-avoid":
        raise ExperimentError(f"--without-synchronous applies to reach-avoid only, not {name}")
    out, agent_path = Path(out), Path(agent_path)
    _check_agent_outside_run(agent_path, out)
    _check_run_files(out)
    graph = load_graph(graph_path)
    scenario = LoadScenario(scenario_name)
    _check_scenario(scenario, scenario_name, graph, graph_path)
    _check_graph_serves(name, graph, graph_path)
    # Babble and grasp-reach start an agent (the other grasp experiments then name
    # grasp-reach as the one to run first); reach and reach-avoid extend one.
    # A re-run of Experiment 2's trial needs the agent it ran with; other re-runs make theirs.
    new_ok = name == "babble" or name in GRASP_EXPERIMENTS or rerun is not None
    new_ok = new_ok and not (rerun is not None and name == "grasp")
    knowledge = load_knowledge(agent_path, missing_ok=new_ok)
    knowledge.check_cameras(graph.cameras, graph_path, agent_path)
    with _locks(out, None if rerun is not None else agent_path):
        # Read again now that no other run can write it: the agent as this run begins.
        knowledge = load_knowledge(agent_path, missing_ok=new_ok)
        knowledge.check_cameras(graph.cameras, graph_path, agent_path)
        return _run_locked(
            name, scenario, scenario_name, graph, graph_path, knowledge, agent_path, trials,
            seed, out, rerun, workers, method, synchronous,
        )  # fmt: skip


def _run_locked(
    name,
    scenario: Scenario,
    scenario_name: str,
    graph,
    graph_path,
    knowledge,
    agent_path,
    trials,
    seed,
    out,
    rerun,
    workers,
    method,
    synchronous,
) -> list[str]:
    if rerun is not None:
        from pps_drake.experiments.rerun import rerun as rerun_trial

        path, agree = rerun_trial(name, graph, out, rerun, scenario, knowledge, seed=seed)
        verdict = "agrees with" if agree else "differs from"
        return [f"{name}: trial {rerun} re-run into {path}; it {verdict} the logged trial"]
    # What made the folder, checked on resume (``TrialLog``): the workcell and the agent
    # as it began; the agent the run itself left matches too (the same command again).
    began = agent_digest(knowledge.to_dict())
    left = _agent_left(out)
    identity = Identity(
        {"scenario": _scenario_digest(scenario), "agent": began},
        {"agent": (left,)} if left else {},
    )
    if name in GRASP_EXPERIMENTS:
        knowledge, info = _run_grasp(
            name,
            scenario,
            scenario_name,
            graph,
            graph_path,
            knowledge,
            agent_path,
            trials,
            seed,
            out,
            workers,
            method,
            identity,
        )
        save_knowledge(knowledge, agent_path)
        _record_agent(out, _began_with(out, began), agent_path)
        return _summary(name, info)
    trials = trials or DEFAULT_TRIALS[name]
    if name == "babble":
        from pps_drake.experiments import babble

        knowledge, info = babble.run(
            graph, knowledge, trials, seed, out, scenario, scenario_name, identity=identity
        )
    elif name == "reach":
        from pps_drake.experiments import reach

        knowledge.require("thresholds", name, agent_path)
        knowledge, info = reach.run(
            graph, knowledge, trials, seed, out, scenario, scenario_name, identity=identity
        )
    else:
        from pps_drake.experiments import reach_avoid

        knowledge.require("thresholds", name, agent_path)
        knowledge.require("naive_bayes", name, agent_path)
        knowledge, info = reach_avoid.run(
            graph,
            knowledge,
            trials,
            seed,
            out,
            scenario,
            scenario_name,
            graph_path=graph_path,
            workers=workers,
            synchronous=synchronous,
            identity=identity,
        )
    save_knowledge(knowledge, agent_path)
    _record_agent(out, _began_with(out, began), agent_path)
    return _summary(name, info)


def _began_with(out: Path, given: str) -> str:
    """The agent the folder's run began with, as its log's header records it (the given
    one when the header is older than the record)."""
    try:
        with (Path(out) / "trials.jsonl").open() as log:
            return json.loads(log.readline())["header"].get("agent", given)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return given


def _summary(name: str, info: dict) -> list[str]:
    results = json.loads(Path(info["results"]).read_text())
    lines = [f"{name}: {results['trials']} trials, results in {info['results']}"]
    naive_bayes = results.get("naive_bayes") or {}
    if (naive_bayes.get("planning_model") or {}).get("fitted") is False:
        why = naive_bayes["planning_model"]["why"]
        lines.append(f"  no Naive Bayes model learned ({why}); reach-avoid needs one")
    not_learned = results.get("thresholds_not_learned") or {}
    if not_learned and not results.get("thresholds"):
        lines.append(
            f"  no change threshold learned in {results['trials']} move"
            f"{'s' * (results['trials'] != 1)} (no camera's IOUs "
            "formed two clusters: the object moved too rarely); reach and reach-avoid need one: "
            f"babble longer: the same command with --trials "
            f"{max(DEFAULT_TRIALS['babble'], 2 * results['trials'])} resumes this run (the "
            f"paper's {DEFAULT_TRIALS['babble']} moves are the default)"
        )
    elif not_learned:
        lines += [f"  no change threshold in {c}: {why}" for c, why in sorted(not_learned.items())]
    if "accuracy_why" in naive_bayes:
        lines.append(f"  nb_accuracy not measured: {naive_bayes['accuracy_why']}")
    for metric, entry in results["metrics"].items():
        gt = entry["ground_truth"]
        perceived = entry["perceived"]
        text = f"  {metric:<36} ground truth {gt['count']}/{gt['n']}"
        if perceived:
            text += f", perceived {perceived['count']}/{perceived['n']}"
        if entry["paper"] is not None:
            text += f", paper {entry['paper']}"
        lines.append(text)
    return lines

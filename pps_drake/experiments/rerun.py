"""Running one trial of a batch again from its log (``pps-drake experiment ... --rerun N``).

The log holds everything a trial depends on: the seed and the trial's index fix its objects
and placements; the agent file the batch started from (``agent_before.json``) and the
records of the trials before it fix what the agent knew. A grasp trial's record holds its
placement, method and opening; Experiment 2's agent (its learned wrist offset) is the agent
file given, the practice's a new one. The re-run's record is written to
``DIR/rerun_N.json`` beside the logged one, with whether the outcomes agree.
"""

from __future__ import annotations

import json
from pathlib import Path

from pps_drake.agent.knowledge import AgentFileError, Knowledge
from pps_drake.experiments.common import setting_for
from pps_drake.experiments.results import ExperimentError, read_log, write_json
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.scenario import Scenario


def _log(out: Path) -> tuple[dict, list[dict]]:
    path = out / "trials.jsonl"
    if not path.is_file():
        raise ExperimentError(f"{path}: no trial log to re-run from")
    lines = read_log(path)
    if not lines or not isinstance(lines[0].get("header"), dict):
        raise ExperimentError(f"{path}: no header line; not a trial log")
    return lines[0]["header"], lines[1:]


RERUNNABLE = ("babble", "reach", "reach-avoid", "grasp-reach", "grasp")


def logged_experiment(out: Path) -> str:
    """The experiment whose trial log is in ``out``, one that can be re-run."""
    name = _log(out)[0].get("experiment")
    if name not in RERUNNABLE:
        raise ExperimentError(
            f"{out}/trials.jsonl is a log of {name!r}; trials can be run again from logs of "
            f"{', '.join(RERUNNABLE)}"
        )
    return name


def logged_trial(out: Path, name: str, records: list[dict], index: int) -> dict:
    """The record of trial number ``index`` in the log of ``out`` (a record without a number:
    by its place in the log); refused where it is missing, or, for babble and reach, whose
    trials each start from the agent the ones before left, where one before it is."""
    numbers = [r.get("trial", k) for k, r in enumerate(records)]
    if index not in numbers:
        held = f"{min(numbers)}..{max(numbers)}" if numbers else "none"
        gaps = " with gaps" if numbers and len(numbers) != max(numbers) - min(numbers) + 1 else ""
        raise AgentFileError(f"{out}/trials.jsonl has trials {held}{gaps}, not {index}")
    if name in ("babble", "reach") and numbers[: numbers.index(index)] != list(range(index)):
        raise AgentFileError(
            f"{out}/trials.jsonl lacks a trial before {index}; a {name} trial is run again "
            "from the agent as the trials before it left it"
        )
    return records[numbers.index(index)]


def check_rerun(out: Path, index: int) -> None:
    """Refuses, before anything starts, a trial ``index`` the log of ``out`` cannot give."""
    _, records = _log(out)
    logged_trial(out, logged_experiment(out), records, index)


def rerun(
    name: str,
    graph: PpsGraph,
    out: Path,
    index: int,
    scenario: Scenario | None = None,
    knowledge: Knowledge | None = None,
    record_path: Path | None = None,
    seed: int | None = None,
) -> tuple[Path, bool]:
    """Re-runs trial ``index`` (its objects those of ``scenario``, else of the graph's;
    ``knowledge``: the agent of a ``grasp`` log) and writes its record to ``record_path``
    (default ``out/rerun_N.json``); returns (path of the new record, outcomes agree). A
    ``seed`` given must be the log's: a re-run repeats a trial at the seed it ran at."""
    header, records = _log(out)
    if name not in RERUNNABLE:
        raise ExperimentError(
            f"--rerun: trials of {name!r} cannot be run again alone; those of "
            f"{', '.join(RERUNNABLE)} can"
        )
    if header.get("experiment", name) != name:
        logged = header["experiment"]
        raise ExperimentError(f"{out}/trials.jsonl is a log of {logged!r}, not {name!r}")
    if header.get("graph") != graph.digest():
        raise AgentFileError(
            f"{out}/trials.jsonl was run with another graph ({header.get('graph')})"
        )
    if seed is not None and seed != header.get("seed"):
        raise ExperimentError(
            f"--seed {seed}: {out}/trials.jsonl was run at seed {header.get('seed')}, and a "
            "re-run repeats a logged trial at the seed it ran at; leave --seed out (or pass "
            f"--seed {header.get('seed')})"
        )
    logged = logged_trial(out, name, records, index)
    seed = header["seed"]
    if record_path is None:
        record_path = out / f"rerun_{index}.json"
        check_record_path(record_path, "--rerun", index)
    if name in ("grasp-reach", "grasp"):
        record, keys = _grasp_trial(name, graph, logged, seed, scenario, knowledge)
        return _write(record_path, index, logged, record, keys)
    setting = setting_for(graph, scenario)
    if name == "babble":
        from pps_drake.experiments import babble

        previous = records[index - 1] if index else None
        record = babble.trial(
            setting,
            graph,
            Knowledge(cameras=sorted(graph.cameras)),
            seed,
            index,
            header["object"],
            previous,
        )
        keys = ("edge", "moved", "ious")
    elif name == "reach":
        from pps_drake.experiments import reach

        knowledge = reach.knowledge_before(out, records, index)
        record = reach.trial(setting, graph, knowledge, seed, header["trials"], index)
        keys = ("plan", "perceived", "ground_truth")
    else:
        from pps_drake.experiments import reach_avoid

        path = out / "agent_before.json"
        knowledge = Knowledge.from_dict(json.loads(path.read_text()), path)
        env = reach_avoid.environments(setting, header["environments"], seed)
        e, role = divmod(index, 2)
        synchronous = header.get("synchronous", True)
        record = reach_avoid.trial(setting, graph, knowledge, env[e], e, role, synchronous)
        keys = ("plan", "perceived", "ground_truth")
    return _write(record_path, index, logged, record, keys)


def _grasp_trial(name, graph, logged: dict, seed: int, scenario, knowledge):
    """A grasp trial again, from its record (placement, method, opening, wrist offset): the
    practice's with a new agent, Experiment 2's with ``knowledge``."""
    from pps_drake.agent.state import Task
    from pps_drake.experiments.grasp_trial import grasp_setting, run_grasp_trial
    from pps_drake.workcell.scenario import ObjectPlacement

    if name == "grasp-reach":
        knowledge = Knowledge(cameras=sorted(graph.cameras))
    elif knowledge is None:
        raise AgentFileError("re-running a grasp trial needs the agent file it ran with (--agent)")
    if "wrist_offset" in logged:  # the offset the trial ran with
        offset = logged["wrist_offset"]
    else:  # an older log: the agent file's, as Experiment 2 gave every method
        offset = (knowledge.grasp.get("wrist") or {}).get("offset") if name == "grasp" else None
    task = Task(
        "grasp", method=logged["method"], opening=logged["opening"], seed=seed,
        wrist_offset=offset,
    )  # fmt: skip
    x, y, yaw = logged["placement"]
    record = run_grasp_trial(
        grasp_setting(graph, scenario), knowledge, task, ObjectPlacement(x=x, y=y, yaw=yaw)
    )
    return record, ("plan", "truth", "perceived_grasp")


RECORD_KEYS = ("trial", "agrees_on", "agrees", "record")  # a re-run's record (``_write``)


def check_record_path(path: Path, option: str, given) -> None:
    """Raises ExperimentError when ``path``, where a re-run's record is to be written, holds
    a file that is not an earlier re-run's record (the run's results.json, an agent file):
    it would be replaced. ``option`` ``given``: what named it. Checked before the re-run."""
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        return
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        data = None
    if not (isinstance(data, dict) and set(data) == set(RECORD_KEYS)):
        raise ExperimentError(
            f"{option} {given}: the re-run's record would replace {path}, which is not an "
            f"earlier re-run's record; move it away, or choose another {option}"
        )


def _same(logged, fresh) -> bool:
    """Whether a re-run's value agrees with the logged one; of a dict, on the keys the log
    has (a log written before a measure was recorded does not say, ``truth.motion``)."""
    if isinstance(logged, dict) and isinstance(fresh, dict) and set(logged) <= set(fresh):
        return all(_same(v, fresh[k]) for k, v in logged.items())
    return logged == fresh


def _write(path: Path, index: int, logged: dict, record: dict, keys) -> tuple[Path, bool]:
    """The re-run's record and whether it agrees on ``keys``, written to ``path``."""
    logged = json.loads(json.dumps(logged))
    fresh = json.loads(json.dumps(record, default=str))
    agree = all(_same(logged.get(k), fresh.get(k)) for k in keys)
    path = write_json(
        path,
        dict(zip(RECORD_KEYS, (index, list(keys), agree, record), strict=True)),
    )
    return path, agree

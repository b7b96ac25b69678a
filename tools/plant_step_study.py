"""Is a longer plant step stable, and does it change the trials? Two studies.

Chains: for each plant step and seed it writes the reach scenario with that step, builds the
Learning Graph in it and runs babble (Experiments 2-3) and reach (Experiment 4) with a fresh
agent, as ``pps-drake`` does. It prints, per run, the CPU seconds of each command, the Bumps
of babble and the full reaches of Experiment 4 (ground truth, and as perceived in
parentheses), and the error of any command that failed (a plant state gone non-finite shows
up here). The agent learns from trial to trial, and one borderline Bump changes the rest of
a run, so chains at different steps are compared by their rates, not trial by trial.

Paired (``--paired FOLDER``, a finished chain): Experiment 5 (reach-avoid, environments of
``--env-seed``) in that chain's Learning Graph with its agent, at each step; or another
experiment (``--experiment``, e.g. grasp-reach) in another graph and agent (``--graph``,
``--agent``). Only the plant step of the trials changes (the graph's percepts stay), so
trials pair up: it prints how many have the same plan and the same ground truth as at the
first step.
With ``--variant YAML`` (repeated) the paired runs change the graph's scenario by each
override instead of by the plant step alone (e.g. ``"sleeping: false"`` against
``"sleeping: true"``), the first variant being the reference.
Each run needs a folder of its own: the tool refuses one that is not empty.

Use development seeds only.

    python tools/plant_step_study.py --steps 0.002,0.004,0.005 --seeds 1,2 --out /tmp/steps
        [--set "plant_config: {sap_near_rigid_threshold: 10.0}"]
    python tools/plant_step_study.py --paired /tmp/steps/step2ms_seed1 --steps 0.002,0.004
        --env-seed 9 --out /tmp/paired
    python tools/plant_step_study.py --paired . --graph grasp.h5 --agent none.json
        --experiment grasp-reach --trials 20 --env-seed 11 --steps 0.002,0.004 --out /tmp/pg
    python tools/plant_step_study.py --paired . --graph g.h5 --agent a.json --env-seed 9
        --variant "{plant_config: {time_step: 0.002}, sleeping: false}"
        --variant "sleeping: true" --out /tmp/pv
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
from pathlib import Path

from pps_drake.graph.store import load_graph, save_graph
from pps_drake.workcell.scenario import DumpScenario, LoadScenario, LoadScenarioText


def _cpu_of_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(command: list[str], log: Path) -> tuple[float, str | None]:
    """CPU seconds of ``pps-drake command`` and its workers (a lower bound if it failed:
    workers it left behind are not counted); its exit status and last line if it failed."""
    before = _cpu_of_children()
    with log.open("w") as out:
        done = subprocess.run(
            [sys.executable, "-m", "pps_drake.cli", *command], stdout=out, stderr=subprocess.STDOUT
        )
    cpu = _cpu_of_children() - before
    if done.returncode == 0:
        return cpu, None
    lines = [line for line in log.read_text().splitlines() if line.strip()]
    return cpu, f"exit status {done.returncode}: {lines[-1] if lines else ''}"


def _counts(results: Path, names: list[str] | None = None) -> dict[str, str]:
    """Each metric of a results.json (``names``, or all) as "true/n (perceived)"."""
    metrics = json.loads(results.read_text())["metrics"]
    counts = {}
    for name in names or list(metrics):
        truth, seen = metrics[name]["ground_truth"], metrics[name]["perceived"]
        counts[name] = f"{truth['count']}/{truth['n']}" + (f" ({seen['count']})" if seen else "")
    return counts


def _fresh(out: Path) -> None:
    """``out`` made empty: an experiment resumes the trial log and agent it finds."""
    if out.exists() and any(out.iterdir()):
        raise SystemExit(f"{out} is not empty: give another --out (a run there would resume)")
    out.mkdir(parents=True, exist_ok=True)


def _ms(step: float) -> float:
    return round(step * 1000, 6)


def study(step: float, seed: int, out: Path, overrides: str | None = None) -> dict:
    """One chain at plant step ``step`` (s) and ``seed``, in ``out``; ``overrides`` is YAML
    applied to the reach scenario first (e.g. other ``plant_config`` settings)."""
    _fresh(out)
    scenario = LoadScenario("reach", overrides=overrides)
    scenario.plant_config.time_step = step
    (out / "reach.yaml").write_text(DumpScenario(scenario))
    graph, agent = str(out / "learning.h5"), str(out / "agent.json")
    given = ["--scenario", str(out / "reach.yaml")]
    commands = {
        "graph": ["build-graph", *given, "--kind", "learning"],
        "babble": ["experiment", "babble", *given, "--graph", graph, "--agent", agent],
        "reach": ["experiment", "reach", *given, "--graph", graph, "--agent", agent],
    }
    row: dict = {"step_ms": _ms(step), "seed": seed, "set": overrides}
    for name, command in commands.items():
        folder = ["--out", graph] if name == "graph" else ["--out", str(out / name)]
        cpu, error = _run([*command, "--seed", str(seed), *folder], out / f"{name}.log")
        row[f"{name}_cpu_s"] = round(cpu, 1)
        if error is not None:
            row["error"] = f"{name}: {error}"
            return row
    row["babble_bumps"] = _counts(out / "babble" / "results.json", ["bump"])["bump"]
    row["reach_full"] = _counts(out / "reach" / "results.json", ["full"])["full"]
    return row


def _trials(folder: Path) -> dict[int, dict]:
    lines = (folder / "trials.jsonl").read_text().splitlines()[1:]
    return {record["trial"]: record for record in map(json.loads, lines)}


def paired(
    graph_path: Path,
    agent_path: Path,
    change: float | str,
    seed: int,
    out: Path,
    experiment: str = "reach-avoid",
    trials: int | None = None,
) -> dict:
    """``experiment`` in the graph with the agent (a fresh one where ``agent_path`` does not
    exist), its trials in the graph's own scenario with one ``change``: a plant step (s),
    or YAML overrides."""
    _fresh(out)
    graph = load_graph(graph_path)
    if isinstance(change, str):
        built = out / "built.yaml"
        built.write_text(graph.info.scenario_yaml)
        scenario = LoadScenario(str(built), overrides=change)
    else:
        scenario = LoadScenarioText(graph.info.scenario_yaml, source=str(graph_path))
        scenario.plant_config.time_step = change
    graph.info.scenario_yaml = DumpScenario(scenario)
    save_graph(graph, out / "graph.h5")
    (out / "scenario.yaml").write_text(graph.info.scenario_yaml)
    if agent_path.exists():  # else a fresh agent
        shutil.copy(agent_path, out / "agent.json")
    command = ["experiment", experiment, "--scenario", str(out / "scenario.yaml")]
    command += ["--graph", str(out / "graph.h5"), "--agent", str(out / "agent.json")]
    command += ["--seed", str(seed), "--out", str(out / "trials")]
    command += [] if trials is None else ["--trials", str(trials)]
    cpu, error = _run(command, out / "trials.log")
    row: dict = {"step_ms": _ms(scenario.plant_config.time_step), "seed": seed}
    row |= {"set": change} if isinstance(change, str) else {}
    row["cpu_s"] = round(cpu, 1)
    if error is not None:
        row["error"] = error
        return row
    return row | _counts(out / "trials" / "results.json")


def _truth(record: dict) -> dict:
    """A trial record's outcomes by ground truth, its true/false entries (reach-avoid:
    ``ground_truth``; grasp: ``truth``, which also holds measured shifts and poses)."""
    truth = record.get("ground_truth", record.get("truth"))
    return {key: value for key, value in truth.items() if isinstance(value, bool)}


def compare(reference: dict[int, dict], trials: dict[int, dict]) -> dict:
    """Of the trials both runs have, how many have the reference's plan and ground truth."""
    both = sorted(reference.keys() & trials.keys())
    return {
        "same_plan": sum(reference[t]["plan"] == trials[t]["plan"] for t in both),
        "same_ground_truth": sum(_truth(reference[t]) == _truth(trials[t]) for t in both),
        "of": len(both),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", default="0.002,0.004,0.005", help="plant steps (s)")
    parser.add_argument("--set", metavar="YAML", help="reach scenario overrides for every run")
    parser.add_argument("--paired", type=Path, metavar="FOLDER", help="a finished chain's folder")
    parser.add_argument("--env-seed", type=int, default=9, help="--paired: the experiment's seed")
    parser.add_argument("--experiment", default="reach-avoid", help="--paired: which one")
    parser.add_argument("--graph", type=Path, help="--paired: this graph, not FOLDER's")
    parser.add_argument("--agent", type=Path, help="--paired: this agent, not FOLDER's")
    parser.add_argument("--trials", type=int, help="--paired: the experiment's trials")
    parser.add_argument(
        "--variant", action="append", metavar="YAML", help="--paired: overrides, in place of steps"
    )
    parser.add_argument("--seeds", default="1", help="chains: development seeds")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    steps = [float(s) for s in args.steps.split(",")]
    if args.paired is not None:
        if args.set is not None:
            parser.error("--set applies to chains; a paired run keeps the chain's scenario")
        graph = args.graph or args.paired / "learning.h5"
        agent = args.agent or args.paired / "agent.json"
        changes = args.variant or steps
        reference = None  # the first step's (or variant's) trials
        for k, change in enumerate(changes):
            name = f"variant{k}" if args.variant else f"step{_ms(change):g}ms"
            out = args.out / f"paired_{name}"
            row = paired(graph, agent, change, args.env_seed, out, args.experiment, args.trials)
            if "error" not in row:
                trials = _trials(out / "trials")
                if k == 0:
                    reference = trials
                elif reference is not None:
                    row.update(compare(reference, trials), reference=str(changes[0]))
            print(json.dumps(row), flush=True)
        return 0
    for step in steps:
        for seed in (int(s) for s in args.seeds.split(",")):
            row = study(step, seed, args.out / f"step{_ms(step):g}ms_seed{seed}", args.set)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Is a longer plant step stable, and does it change the trials? Two studies.

Chains: for each plant step and seed it writes the reach scenario with that step, builds the
Learning Graph in it and runs babble (Experiments 2-3) and reach (Experiment 4) with a fresh
agent, as ``pps-drake`` does. It prints, per run, the CPU seconds of each command, the Bumps
of babble and the full reaches of Experiment 4 (ground truth, and as perceived in
parentheses), and the error of any command that failed (a plant state gone non-finite shows
up here). The agent learns from trial to trial, and one borderline Bump changes the rest of
a run, so chains at different steps are compared by their rates, not trial by trial.

Paired (``--paired FOLDER``, a finished chain): Experiment 5 (reach-avoid, environments of
``--env-seed``) in that chain's Learning Graph with its agent, at each step. Only the plant
step of the trials changes (the graph's percepts are the chain's), so trials pair up: it
prints how many have the same plan and the same ground truth as at the first step.

Use development seeds only.

    python tools/plant_step_study.py --steps 0.002,0.004,0.005 --seeds 1,2 --out /tmp/steps
        [--set "plant_config: {sap_near_rigid_threshold: 10.0}"]
    python tools/plant_step_study.py --paired /tmp/steps/step2ms_seed1 --steps 0.002,0.004
        --env-seed 9 --out /tmp/paired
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
from pps_drake.scenario import DumpScenario, LoadScenario, LoadScenarioText


def _cpu_of_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(command: list[str], log: Path) -> tuple[float, str | None]:
    """CPU seconds of ``pps-drake command``; the last line of its error output if it failed."""
    before = _cpu_of_children()
    with log.open("w") as out:
        done = subprocess.run(
            [sys.executable, "-m", "pps_drake.cli", *command], stdout=out, stderr=subprocess.STDOUT
        )
    cpu = _cpu_of_children() - before
    if done.returncode == 0:
        return cpu, None
    lines = [line for line in log.read_text().splitlines() if line.strip()]
    return cpu, lines[-1] if lines else f"exit status {done.returncode}"


def _count(results: Path, metric: str) -> str:
    metrics = json.loads(results.read_text())["metrics"][metric]
    truth, seen = metrics["ground_truth"], metrics["perceived"]
    return f"{truth['count']}/{truth['n']} ({seen['count']})"


def study(step: float, seed: int, out: Path, overrides: str | None = None) -> dict:
    """One chain at plant step ``step`` (s) and ``seed``, in ``out``; ``overrides`` is YAML
    applied to the reach scenario first (e.g. other ``plant_config`` settings)."""
    out.mkdir(parents=True, exist_ok=True)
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
    row: dict = {"step_ms": step * 1000, "seed": seed, "set": overrides}
    for name, command in commands.items():
        folder = ["--out", graph] if name == "graph" else ["--out", str(out / name)]
        cpu, error = _run([*command, "--seed", str(seed), *folder], out / f"{name}.log")
        row[f"{name}_cpu_s"] = round(cpu, 1)
        if error is not None:
            row["error"] = f"{name}: {error}"
            return row
    row["babble_bumps"] = _count(out / "babble" / "results.json", "bump")
    row["reach_full"] = _count(out / "reach" / "results.json", "full")
    return row


def _trials(folder: Path) -> dict[int, dict]:
    lines = (folder / "trials.jsonl").read_text().splitlines()[1:]
    return {record["trial"]: record for record in map(json.loads, lines)}


def paired(chain: Path, step: float, env_seed: int, out: Path) -> dict:
    """Experiment 5 in ``chain``'s Learning Graph with its agent, the trials at ``step``."""
    out.mkdir(parents=True, exist_ok=True)
    graph = load_graph(chain / "learning.h5")
    scenario = LoadScenarioText(graph.info.scenario_yaml, source=f"{chain}/learning.h5")
    scenario.plant_config.time_step = step
    graph.info.scenario_yaml = DumpScenario(scenario)
    save_graph(graph, out / "learning.h5")
    (out / "reach.yaml").write_text(graph.info.scenario_yaml)
    shutil.copy(chain / "agent.json", out / "agent.json")
    command = ["experiment", "reach-avoid", "--scenario", str(out / "reach.yaml")]
    command += ["--graph", str(out / "learning.h5"), "--agent", str(out / "agent.json")]
    command += ["--seed", str(env_seed), "--out", str(out / "reach_avoid")]
    cpu, error = _run(command, out / "reach_avoid.log")
    row: dict = {"step_ms": step * 1000, "env_seed": env_seed, "cpu_s": round(cpu, 1)}
    if error is not None:
        row["error"] = error
        return row
    for metric in ("reach", "avoid", "both"):
        row[metric] = _count(out / "reach_avoid" / "results.json", metric)
    return row


def compare(reference: dict[int, dict], trials: dict[int, dict]) -> dict:
    """How many trials have the reference's plan, and its ground truth."""
    return {
        "same_plan": sum(reference[t]["plan"] == r["plan"] for t, r in trials.items()),
        "same_ground_truth": sum(
            reference[t]["ground_truth"] == r["ground_truth"] for t, r in trials.items()
        ),
        "of": len(trials),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", default="0.002,0.004,0.005", help="plant steps (s)")
    parser.add_argument("--seeds", default="1", help="development seeds")
    parser.add_argument("--set", metavar="YAML", help="reach scenario overrides for every run")
    parser.add_argument("--paired", type=Path, metavar="FOLDER", help="a finished chain's folder")
    parser.add_argument("--env-seed", type=int, default=9, help="--paired: environments' seed")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.paired:
        reference = None
        for step in (float(s) for s in args.steps.split(",")):
            out = args.out / f"paired_step{step * 1000:g}ms"
            row = paired(args.paired, step, args.env_seed, out)
            if "error" not in row:
                trials = _trials(out / "reach_avoid")
                reference = reference or trials
                row.update(compare(reference, trials))
            print(json.dumps(row), flush=True)
        return 0
    for step in (float(s) for s in args.steps.split(",")):
        for seed in (int(s) for s in args.seeds.split(",")):
            row = study(step, seed, args.out / f"step{step * 1000:g}ms_seed{seed}", args.set)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

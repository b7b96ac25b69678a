"""``pps-drake reproduce``: both papers' graphs and experiments, in order, into one folder,
then a report of our numbers beside the papers'.

Each step is one ``pps-drake`` command, run in its own process (its log under ``logs/``).
``steps.json`` records every finished step with its wall time; a step found there is not
run again, and an interrupted one is rerun with the same command, which resumes it (an
experiment from its trial log, a build from its checkpoint). Nothing finished is redone or
lost, however the run was stopped. The one exception is a graph whose file is gone (a run's
folder can be kept without its graphs, as ``results/`` is): ``steps.json`` keeps its summary
for the report, and it is built again, to the digest recorded, only when a step still to
run reads it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pps_drake.files import hold_lock
from pps_drake.provenance import code_state, provenance
from pps_drake.reproduce.engines import (  # noqa: F401
    ENGINES,
    LocalEngine,
    RayEngine,
    run_step,
    step_clock,
    step_cpus,
    timed_step,
)
from pps_drake.reproduce.folder import (  # noqa: F401
    STEPS_FILE,
    StepLog,
    agent_changed,
    agent_file,
    built_graph,
    check_adoptable,
    file_digest,
    needed_again,
    step_log,
    unlearned_thresholds,
)
from pps_drake.run_plan import (  # noqa: F401
    FULL,
    PAPERS,
    QUICK,
    Exp6Graph,
    ReproduceError,
    Scale,
    Step,
    exp6_graphs,
    grasp_steps,
    plan,
    reach_steps,
)
from pps_drake.workcell.scenario import LoadScenario, builtin_scenarios


def reproduce(
    out: Path,
    papers: tuple[str, ...] = PAPERS,
    seeds: list[int] = (1,),
    scale: Scale = FULL,
    workers: int | None = None,
    say: Callable[[str], None] = print,
    engine: str = "local",
    scenario: Path | None = None,
) -> Path:
    """Runs every step not yet done, then writes ``report.md`` and ``report.html``; returns
    the report's path. Each chain (a paper at a seed) runs its steps in order; ``engine``
    "local" runs the chains one after another here, "ray" all at once on a Ray cluster
    (``RayEngine``), with the same commands and so the same results. ``scenario``, a
    user's YAML file for a single paper, replaces its built-in workcell. A failed step is
    recorded with its log's last lines; the rest of its chain waits ("blocked"), the other
    chains go on, and the next run retries them. A second run into the same --out is
    refused at once."""
    if engine not in ENGINES:
        raise ReproduceError(f"engine {engine!r}: expected one of {', '.join(ENGINES)}")
    out = Path(out).resolve()
    settings = {"papers": list(papers), "seeds": list(seeds), "scale": scale.name}
    if scenario is not None:
        name = str(scenario)
        if name not in builtin_scenarios():  # a file of the user's: the same from any folder
            if Path(name).is_dir():
                raise ReproduceError(
                    f"--scenario {name}: is a folder; expected a scenario YAML file or a "
                    f"built-in name ({', '.join(builtin_scenarios())})"
                )
            name = str(Path(name).resolve())
        workcell = LoadScenario(name)  # a bad file fails here, naming what is wrong
        if "grasp" in papers and not any(c.depth for c in workcell.cameras.values()):
            raise ReproduceError(
                f"--scenario {name}: key 'cameras' ({', '.join(sorted(workcell.cameras))}) has "
                "no depth camera, and the grasp paper's agent plans from RGB-D percepts; give "
                "a camera 'depth: true' (as the built-in 'grasp' scenario does)"
            )
        settings["scenario"] = name
    steps = plan(papers, list(seeds), scale, workers, settings.get("scenario"))

    def refusal(why: str) -> ReproduceError:
        return ReproduceError(f"--out {out}: {why}")

    # One run per folder: a second would run the same steps beside the first (refused by
    # each step's own lock, and recorded as failed), and rewrite steps.json and the report.
    with hold_lock(out / ".lock", refusal, "wait for that run to end, or use another --out"):
        return _run_steps(out, steps, settings, scale, workers, say, engine)


def _run_steps(
    out: Path,
    steps: list[Step],
    settings: dict,
    scale: Scale,
    workers: int | None,
    say: Callable[[str], None],
    engine: str,
) -> Path:
    """``reproduce``'s steps, its --out held."""
    from pps_drake.report.reproduction import write_report

    log = StepLog.open(out / STEPS_FILE, settings)
    check_adoptable(out, steps, frozenset(k for k in log.data["steps"] if log.done(k)))
    tree = code_state()
    if tree["dirty"]:
        say(
            f"warning: the checkout at {tree['commit']} has uncommitted changes; the results "
            "will not say which code made them (each step records provenance.dirty true)"
        )
    chains: dict[tuple[str, int], list[tuple[int, Step]]] = {}
    for number, step in enumerate(steps, 1):
        chains.setdefault((step.paper, step.seed), []).append((number, step))
    waiting = list(chains.values())  # each chain's steps still to look at, in order
    runner = LocalEngine() if engine == "local" else RayEngine()
    out.mkdir(parents=True, exist_ok=True)
    running: dict = {}  # handle -> (step, the rest of its chain, its provenance)

    def fail(step: Step, rest: list, note: str, seconds=0.0, graph=None, code=None) -> None:
        """Records ``step`` failed and the ``rest`` of its chain blocked."""
        log.record(step, "failed", seconds, note, graph, code)
        say(f"  failed: {note}")
        for _, later in rest:  # they need what the failed step makes; retried next run
            if not log.done(later.key):
                log.record(later, "blocked", 0.0, f"waits for {step.key}")

    def start(chain: list[tuple[int, Step]]) -> None:
        while chain:
            number, step = chain.pop(0)
            later = [s for _, s in chain if not log.done(s.key)]
            entry = log.data["steps"].get(step.key, {})
            built = step.args[0] == "build-graph" and (out / step.key).exists()
            if built and log.done(step.key) and "graph" not in entry:
                _, _, graph = built_graph(step, out, None)  # a run from before summaries
                if graph:
                    log.record(step, "done", entry["seconds"], graph=graph)
            if log.done(step.key) and not needed_again(step, later, out):
                continue
            say(f"[{number}/{len(steps)}] {step.command}")
            chain_of = (step.paper, step.seed)
            before = [s for s in steps[: number - 1] if (s.paper, s.seed) == chain_of]
            changed = agent_changed(step, before, out, log)
            if changed:
                fail(step, chain, changed)
                return
            code = provenance(["pps-drake", *step.args])  # the code the step starts with
            running[runner.submit(step, out, step_cpus(step, workers))] = (step, chain, code)
            return

    try:
        while waiting or running:
            while waiting and len(running) < runner.slots:
                start(waiting.pop(0))
            if not running:
                continue
            handle, (outcome, note, seconds) = runner.next_done(list(running))
            step, rest, code = running.pop(handle)
            graph = None
            if outcome == "done" and step.args[0] == "build-graph":
                recorded = log.data["steps"].get(step.key, {}).get("graph")
                outcome, note, graph = built_graph(step, out, recorded)
            if outcome == "done":
                written = agent_file(step)
                agent = file_digest(out / written) if written else None
                log.record(step, outcome, seconds, note, graph, code, agent)
                waiting.insert(0, rest)  # the chain goes on before the next one starts
                continue
            fail(step, rest, note, seconds, graph, code)
    finally:
        runner.close()
    return write_report(out, steps, log.data, scale)

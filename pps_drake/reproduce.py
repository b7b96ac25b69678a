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

import hashlib
import json
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pps_drake.files import hold_lock, write_atomically
from pps_drake.graph.store import GraphFileError, graph_summary
from pps_drake.provenance import code_state, provenance
from pps_drake.run_plan import FULL, QUICK, Exp6Graph, Scale, exp6_graphs  # noqa: F401
from pps_drake.workcell.scenario import LoadScenario, builtin_scenarios

PAPERS = ("reach", "grasp")
STEPS_FILE = "steps.json"


class ReproduceError(ValueError):
    """A run folder that cannot be resumed with these settings."""


@dataclass(frozen=True)
class Step:
    """One command of the chain. ``key``: its name, unique in the run (also its output's
    folder or file, relative to the run's folder); ``args``: the ``pps-drake`` arguments, or
    ("copy", source, destination) for a copy of an agent file."""

    key: str
    paper: str
    seed: int
    args: tuple[str, ...]
    title: str = ""

    @property
    def command(self) -> str:
        if self.args[0] == "copy":
            return f"cp {self.args[1]} {self.args[2]}"
        return "pps-drake " + shlex.join(self.args)


# fmt: off
def _trials(count: int | None) -> str:
    return "" if count is None else f" --trials {count}"


def _workers(workers: int | None) -> str:
    return "" if workers is None else f" --workers {workers}"


def _step(key: str, paper: str, seed: int, command: str, title: str = "") -> Step:
    return Step(key, paper, seed, tuple(shlex.split(command)), title)


def reach_steps(
    seed: int, scale: Scale, workers: int | None, scenario: str = "reach"
) -> list[Step]:
    """The reach paper's chain for one seed: the Learning Graph, babbling (Experiments
    2-3), reaching (Experiment 4), reach-avoid in the Learning Graph (Experiment 5), then
    each sampled graph (``exp6_graphs``: ours, hand in view, and at the papers' scale the
    paper's literal one and the ablation's) followed at once by the Experiments 6 run in it,
    so that a run stopped between graphs needs none of them again. Each Experiment 6 starts
    from the agent as Experiment 4 left it. ``scenario``: a built-in name or a YAML file."""
    d, scenario = f"reach/seed{seed}", shlex.quote(scenario)
    build = f"build-graph --scenario {scenario} --seed {seed}"
    agent = f"{d}/agent.json"

    def experiment(name, graph, out, trials, agent_file=agent, parallel=False, extra=""):
        return (
            f"experiment {name} --scenario {scenario} --graph {d}/{graph} --agent {agent_file} "
            f"--seed {seed}{_trials(trials)}{_workers(workers) if parallel else ''}{extra} "
            f"--out {d}/{out}"
        )

    graphs = exp6_graphs(scale)
    steps = [
        _step(f"{d}/learning.h5", "reach", seed,
              f"{build} --kind learning --out {d}/learning.h5", "the Learning Graph"),
        _step(f"{d}/exp2_babble", "reach", seed,
              experiment("babble", "learning.h5", "exp2_babble", scale.babble),
              "Experiments 2-3: babbling"),
        _step(f"{d}/exp4_reach", "reach", seed,
              experiment("reach", "learning.h5", "exp4_reach", scale.reach),
              "Experiment 4: learning to reach"),
    ]
    steps += [_step(f"{d}/{g.agent}", "reach", seed, f"copy {agent} {d}/{g.agent}")
              for g in graphs]
    steps.append(_step(f"{d}/exp5_reach_avoid_learning", "reach", seed,
                       experiment("reach-avoid", "learning.h5", "exp5_reach_avoid_learning",
                                  scale.reach_avoid, parallel=True),
                       "Experiment 5: reach and avoid, Learning Graph"))
    by_file: dict[str, list[Exp6Graph]] = {}
    for g in graphs:
        by_file.setdefault(g.graph, []).append(g)
    for file, runs in by_file.items():  # each graph once, in order, then its runs
        first = runs[0]
        sampling = " --sampling hand-in-view" if first.sampling == "hand-in-view" else ""
        steps.append(_step(f"{d}/{file}", "reach", seed,
                           f"{build} --kind sampled --nodes {scale.reach_nodes} "
                           f"--swept {first.swept}{sampling} --out {d}/{file}",
                           f"the sampled graph: {first.title}"))
        for g in runs:
            extra = "" if g.synchronous else " --without-synchronous"
            steps.append(_step(f"{d}/{g.out}", "reach", seed,
                               experiment("reach-avoid", g.graph, g.out, scale.reach_avoid,
                                          f"{d}/{g.agent}", parallel=True, extra=extra),
                               f"Experiment 6: reach and avoid, {g.title}"))
    return steps


def grasp_steps(
    seed: int, scale: Scale, workers: int | None, scenario: str = "grasp"
) -> list[Step]:
    """The grasp paper's chain for one seed: the graph (the scenario's own settings), reach
    practice with the reflex, Experiment 1 (openness), our wrist practice, and Experiment 2
    with every method. ``scenario``: a built-in name or a YAML file."""
    d, scenario = f"grasp/seed{seed}", shlex.quote(scenario)
    nodes = "" if scale.grasp_nodes is None else f" --nodes {scale.grasp_nodes}"
    nodes += "" if scale.grasp_radius is None else f" --radius {scale.grasp_radius}"

    def experiment(name, out, trials=None):
        return (
            f"experiment {name} --scenario {scenario} --graph {d}/grasp.h5 --agent {d}/agent.json "
            f"--seed {seed}{_trials(trials)}{_workers(workers)} --out {d}/{out}"
        )

    return [
        _step(f"{d}/grasp.h5", "grasp", seed,
              f"build-graph --scenario {scenario} --kind sampled{nodes} --seed {seed} "
              f"--out {d}/grasp.h5", "the grasp graph"),
        _step(f"{d}/practice", "grasp", seed,
              experiment("grasp-reach", "practice", scale.grasp_reach),
              "reach practice with the reflex"),
        _step(f"{d}/exp1", "grasp", seed, experiment("grasp-openness", "exp1"),
              "Experiment 1: the open gripper"),
        _step(f"{d}/wrist", "grasp", seed,
              experiment("grasp-wrist", "wrist", scale.grasp_wrist),
              "the wrist's practice (ours)"),
        _step(f"{d}/exp2", "grasp", seed, experiment("grasp", "exp2", scale.grasp),
              "Experiment 2: choosing the final edge"),
    ]
# fmt: on


def plan(
    papers: tuple[str, ...], seeds: list[int], scale: Scale, workers=None, scenario=None
) -> list[Step]:
    """Every step of the run, in the order they must run; ``scenario`` (a YAML file, for a
    single paper) replaces the paper's built-in scenario."""
    if scenario is not None and len(papers) != 1:
        raise ReproduceError(
            f"--scenario {scenario}: a scenario is one paper's workcell; give --paper reach "
            "or --paper grasp with it"
        )
    makers = {"reach": reach_steps, "grasp": grasp_steps}
    return [
        step
        for paper in papers
        for seed in seeds
        for step in makers[paper](seed, scale, workers, scenario or paper)
    ]


@dataclass
class StepLog:
    """``steps.json``: the run's settings and each step's outcome ("done" or "failed"), wall
    seconds, command and, for a failure, the last lines of its log; for a graph, its summary
    (``graph_summary``), so that the report and a rebuild can do without the file."""

    path: Path
    data: dict = field(default_factory=dict)

    @classmethod
    def open(cls, path: Path, settings: dict) -> StepLog:
        if path.exists():
            try:
                data = json.loads(path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as e:
                raise ReproduceError(
                    f"{path}: not a readable steps file ({e}); it may have been cut off: "
                    "remove it to run every step again (their outputs in the folder stay)"
                ) from None
            if not isinstance(data, dict) or not isinstance(data.get("steps"), dict):
                raise ReproduceError(
                    f"{path}: not a steps file of pps-drake reproduce (no 'steps' object); "
                    "give another --out, or remove it to run every step again"
                )
            for key, entry in data["steps"].items():
                problem = _step_problem(entry)
                if problem:
                    raise ReproduceError(
                        f"{path}: step {key!r} {problem}, not a step's record; the file is "
                        "damaged: remove it to run every step again (their outputs in the "
                        "folder stay)"
                    )
            if data.get("settings") != settings:
                raise ReproduceError(
                    f"{path} belongs to a run with other settings ({data.get('settings')}); "
                    f"give another --out, or the same settings ({settings}) to resume it"
                )
        else:
            data = {"settings": settings, "steps": {}}
        return cls(path, data)

    def done(self, key: str) -> bool:
        return self.data["steps"].get(key, {}).get("outcome") == "done"

    def record(
        self,
        step: Step,
        outcome: str,
        seconds: float,
        note: str = "",
        graph: dict | None = None,
        code: dict | None = None,
        agent: str | None = None,
    ) -> None:
        """``code``: the step's provenance, taken as it started; a step recorded again
        without one keeps the provenance it had. ``agent``: the SHA-256 of the agent file
        the step wrote (``agent_file``), as it left it."""
        entry = {"outcome": outcome, "seconds": round(seconds, 1), "command": step.command}
        if agent is not None:
            entry["agent"] = agent
        previous = self.data["steps"].get(step.key, {})
        code = code or previous.get("provenance")
        if code is not None:
            entry["provenance"] = code
        if note:
            entry["note"] = note
        if "graph" in previous:  # built before: the run's results came from that graph
            entry["seconds"], entry["graph"] = previous["seconds"], previous["graph"]
        elif graph is not None:
            entry["graph"] = graph
        self.data["steps"][step.key] = entry
        write_atomically(self.path, json.dumps(self.data, indent=1))


OUTCOMES = ("done", "failed", "blocked")  # a step's, as ``StepLog.record`` writes them


def _step_problem(entry) -> str | None:
    """What makes ``entry`` of steps.json no step record as ``StepLog.record`` writes it
    (read on resume, by the report and by a rebuild), or None."""
    if not isinstance(entry, dict):
        return f"is {type(entry).__name__} {entry!r}"[:120]
    if entry.get("outcome") not in OUTCOMES:
        return f"has outcome {entry.get('outcome')!r}"[:120]
    seconds = entry.get("seconds")
    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not seconds >= 0:
        return f"has seconds {seconds!r}"[:120]
    parts = (("command", str), ("note", str), ("provenance", dict), ("graph", dict), ("agent", str))
    for part, kind in parts:
        if part in entry and not isinstance(entry[part], kind):
            return f"has {part} {entry[part]!r}"[:120]
    if "graph" in entry and not isinstance(entry["graph"].get("digest"), str):
        return "has a graph summary without its digest"
    return None


def built_graph(step: Step, root: Path, recorded: dict | None) -> tuple[str, str, dict | None]:
    """A finished build's outcome, note and summary: "failed" if its file cannot be read,
    or if it was built again to another digest than the one the run recorded."""
    try:
        graph = graph_summary(root / step.key)
    except GraphFileError as e:
        return "failed", str(e), None
    if recorded and recorded["digest"] != graph["digest"]:
        return (
            "failed",
            (
                f"built again, {step.key} has digest {graph['digest']}, not the run's "
                f"{recorded['digest']}: restore the graph the run's results came from, or start "
                "a new run in another folder"
            ),
            None,
        )
    return "done", "", graph


def needed_again(step: Step, later: list[Step], root: Path) -> bool:
    """Whether a finished graph must be built again: its file is gone (a run's folder keeps
    results, not graphs) and a step still to run reads it."""
    return (
        step.args[0] == "build-graph"
        and not (root / step.key).exists()
        and any(step.key in s.args for s in later)
    )


def _end_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """The step's process is killed when the reproduce process dies (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def step_log(step: Step, root: Path) -> Path:
    """The step's log, in the run's ``logs/`` folder."""
    return Path(root) / "logs" / (step.key.replace("/", "_") + ".log")


def run_step(step: Step, root: Path) -> tuple[str, str]:
    """Runs one step in ``root``; returns (outcome, note)."""
    if step.args[0] == "copy":
        try:
            shutil.copyfile(root / step.args[1], root / step.args[2])
        except OSError as e:
            return "failed", str(e)
        return "done", ""
    args = list(step.args)
    if args[0] == "build-graph":
        if (root / f"{step.key}.partial").exists():
            args.append("--resume")
        elif (root / step.key).exists():  # finished, but stopped before it was recorded
            try:
                graph_summary(root / step.key)
                return "done", ""
            except GraphFileError:
                pass
    log_path = step_log(step, root)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    (root / step.key).parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a") as log:
        log.write(f"$ pps-drake {' '.join(args)}\n")
        log.flush()
        result = subprocess.run(
            [sys.executable, "-m", "pps_drake.cli", *args],
            cwd=root,
            stdout=log,
            stderr=subprocess.STDOUT,
            preexec_fn=_end_with_parent if sys.platform.startswith("linux") else None,
        )
    if result.returncode == 0:
        return "done", ""
    tail = [line for line in log_path.read_text().splitlines() if line.strip()][-3:]
    return "failed", " / ".join(tail)[-400:]


CLOCK_EVERY = 30.0  # s between saves of a running step's wall time


def step_clock(step: Step, root: Path) -> Path:
    """Where a step's wall time so far is kept while it runs, beside its log."""
    return step_log(step, root).with_suffix(".seconds")


def timed_step(step: Step, root: Path) -> tuple[str, str, float]:
    """``run_step`` and its wall seconds over every attempt: what an engine's worker
    returns. A running step saves its time so far every CLOCK_EVERY s (``step_clock``), so
    a step killed and resumed counts its earlier attempts too, up to their last save."""
    clock = step_clock(step, root)
    try:
        before = float(clock.read_text())
    except (OSError, ValueError):
        before = 0.0
    start, stop = time.monotonic(), threading.Event()

    def save() -> None:
        while not stop.wait(CLOCK_EVERY):
            write_atomically(clock, f"{before + time.monotonic() - start:.1f}")

    saver = threading.Thread(target=save, daemon=True)
    saver.start()
    try:
        outcome, note = run_step(step, Path(root))
    finally:
        stop.set()
        saver.join()
    seconds = before + time.monotonic() - start
    if outcome == "done":
        clock.unlink(missing_ok=True)
    else:  # a retry adds to it: its trials resume from this attempt's
        write_atomically(clock, f"{seconds:.1f}")
    return outcome, note, seconds


ENGINES = ("local", "ray")
SERIAL = ("babble", "reach")  # experiments whose trials learn from each other: one process


def step_cpus(step: Step, workers: int | None) -> int:
    """The CPUs a step keeps busy: one for a copy or a serial experiment, else its
    --workers, or every core (a build's default --jobs, an experiment's default workers)."""
    if step.args[0] == "copy" or (step.args[0] == "experiment" and step.args[1] in SERIAL):
        return 1
    if step.args[0] == "experiment" and workers:
        return workers
    return os.cpu_count() or 1


class LocalEngine:
    """Runs one step at a time, here (each step's trials still run in --workers processes)."""

    slots = 1  # chains in flight

    def __init__(self) -> None:
        self._done: dict[int, tuple[str, str, float]] = {}

    def submit(self, step: Step, root: Path, cpus: int) -> int:
        handle = len(self._done)
        self._done[handle] = timed_step(step, root)
        return handle

    def next_done(self, handles: list) -> tuple[object, tuple[str, str, float]]:
        return handles[0], self._done.pop(handles[0])

    def close(self) -> None:
        pass


CONNECT_TIMEOUT = 10.0  # s to wait for a Ray cluster's address to answer


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raises ReproduceError unless something answers at a Ray ``address`` (``host:port``,
    ``ray://host:port``; ``auto`` and ``local`` are Ray's to find) within ``timeout``
    seconds: Ray itself retries an address that answers nothing for minutes, silently."""
    if address in ("auto", "local"):
        return
    where = address.split("://", 1)[-1]
    host, _, port = where.rpartition(":")
    if not host or not port.isdigit():
        raise ReproduceError(f"RAY_ADDRESS={address}: expected host:port or ray://host:port")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise ReproduceError(
            f"RAY_ADDRESS={address}: nothing answered within {timeout:g} s "
            f"({e.strerror or e}); is the cluster up (ray start --head) and reachable?"
        ) from None


class RayEngine:
    """Sends steps to a Ray cluster (the one ``RAY_ADDRESS`` names, else one Ray starts on
    this machine): every chain (paper, seed) in flight at once, each step a task asking for
    the CPUs it keeps busy (``step_cpus``, at most the largest node's). The run's folder
    must be one path that every node sees, with pps_drake installed on each."""

    slots = 1 << 30  # Ray schedules the chains by the CPUs they ask for

    def __init__(self) -> None:
        try:
            import ray
        except ImportError as e:
            raise ReproduceError(
                "--engine ray needs Ray, an optional extra: pip install 'pps_drake[cluster]' "
                "(from a checkout: pip install -e '.[cluster]')"
            ) from e
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            address = os.environ.get("RAY_ADDRESS")
            if address:
                check_reachable(address)
            local = {} if address else {"include_dashboard": False}
            try:
                ray.init(log_to_driver=False, **local)
            except Exception as e:  # Ray's own: refused, authentication, versions
                first = (str(e).strip().splitlines() or [""])[0][:300]
                where = f"the cluster at RAY_ADDRESS={address}" if address else "a local Ray"
                raise ReproduceError(
                    f"Ray could not start {where}: {type(e).__name__}: {first}"
                ) from None
        self._task = ray.remote(timed_step)

    def submit(self, step: Step, root: Path, cpus: int):
        # No more than the largest node has, or Ray would hold the task back for ever.
        largest = max(
            (n["Resources"].get("CPU", 0) for n in self._ray.nodes() if n.get("Alive")),
            default=1,
        )
        return self._task.options(num_cpus=max(1, min(cpus, largest))).remote(step, str(root))

    def next_done(self, handles: list) -> tuple[object, tuple[str, str, float]]:
        (ready,), _ = self._ray.wait(handles, num_returns=1)
        try:
            return ready, self._ray.get(ready)
        except Exception as e:  # a worker lost, a node gone: the step failed, the run goes on
            return ready, ("failed", f"Ray: {type(e).__name__}: {e}"[-400:], 0.0)

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()


REPORTS = ("report.md", "report.html")


def agent_file(step: Step) -> str | None:
    """The agent file (relative to the run's folder) a step writes: an experiment's
    ``--agent``, which it reads and extends, or a copy's destination."""
    if step.args[0] == "copy":
        return step.args[2]
    if step.args[0] == "experiment" and "--agent" in step.args:
        return step.args[step.args.index("--agent") + 1]
    return None


def file_digest(path: Path) -> str | None:
    """The SHA-256 of a file's bytes, None when there is no file."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except (FileNotFoundError, IsADirectoryError):
        return None


def agent_changed(step: Step, before: list[Step], root: Path, log: StepLog) -> str | None:
    """Why ``step`` must not run on its agent file, or None: the file is not as the last
    finished step of ``before`` that wrote it left it (its SHA-256 in steps.json), so it was
    replaced or edited since, and the run's results would come from an agent it did not
    make."""
    name = agent_file(step)
    if name is None or step.args[0] == "copy":
        return None
    writers = [s for s in before if agent_file(s) == name and log.done(s.key)]
    recorded = log.data["steps"][writers[-1].key].get("agent") if writers else None
    if recorded is None:
        return None
    now = file_digest(root / name)
    if now == recorded:
        return None
    state = "is gone" if now is None else f"has SHA-256 {now[:12]}…"
    return (
        f"{name} {state}, not as step {writers[-1].key} left it ({recorded[:12]}…): it was "
        "replaced or edited since; restore it, or start a new run in another --out"
    )


def unlearned_thresholds(out: Path, steps: dict) -> list[str]:
    """The babble steps recorded done in ``steps`` (steps.json's) whose agent learned no
    change threshold: every reach step after one fails for want of it, and a rerun fails the
    same way, for the babble is done and the same seed babbles the same moves."""
    found = []
    for key, entry in steps.items():
        if not key.endswith("/exp2_babble") or entry.get("outcome") != "done":
            continue
        try:
            results = json.loads((out / key / "results.json").read_text())
        except (OSError, ValueError):
            continue
        if isinstance(results, dict) and results.get("thresholds_not_learned"):
            if not results.get("thresholds"):
                found.append(key)
    return found


def check_adoptable(out: Path, steps: list[Step], done: frozenset[str] = frozenset()) -> None:
    """Raises ReproduceError unless ``out`` is a folder this run may take as its own: one
    with a steps.json (``StepLog.open`` checks its settings) whose steps' outputs and agent
    files were all made by the run (a step ``done`` in it, or begun: its log in ``logs/``),
    or one without that holds nothing but what a reproduce run of these ``steps`` writes
    before its first steps.json (each step's log in ``logs/`` as the step starts, then what
    the step makes) or after it (a run whose steps.json was removed to run every step
    again). A step's outputs are adopted only where the run's records show that reproduce
    ran it: a user's ``learning.h5`` is not taken for a finished step 1, nor their
    ``agent.json`` extended, nor their ``report.md`` overwritten. Checked before anything
    is written."""
    if not out.is_dir():
        return
    recorded = (out / STEPS_FILE).exists() or (out / STEPS_FILE).is_symlink()
    made = [s for s in steps if step_log(s, out).is_file() or (recorded and s.key in done)]
    ours: set[str] = set()  # paths (relative to out) of files and folders the run made
    for step in made:
        ours.add(step.key)
        if step.args[0] == "experiment":
            for flag in ("--agent", "--graph"):
                if flag in step.args:
                    ours.add(step.args[step.args.index(flag) + 1])
    for step in steps:  # copies of an agent file the run made (they keep no log)
        if step.args[0] == "copy" and step.args[1] in ours:
            ours.add(step.args[2])
    if recorded:  # the run's own folder: only its steps' outputs are checked
        unmade = []
        for step in steps:
            for path in (step.key, agent_file(step)):
                if path and path not in ours and path not in unmade and (out / path).exists():
                    unmade.append(path)
        if unmade:
            raise ReproduceError(
                f"--out {out}: holds {', '.join(unmade[:3])}, which no step of its "
                f"{STEPS_FILE} made (none is recorded done there, and logs/ has no log of "
                "one); move it out of the folder, or give another --out; nothing was written"
            )
        return
    logs = {step_log(step, out).stem for step in steps}  # its .log and .seconds, by step

    def strays(path: Path) -> list[str]:
        """The paths at or under ``path`` (relative to out) that the run did not make."""
        relative = path.relative_to(out).as_posix()
        if relative in ours or path.name.endswith(".lock"):
            return []
        if any(relative.startswith(f"{p}.") for p in ours):
            return []  # beside a step's output: a build's .partial, a .tmp
        folder = path.is_dir() and not path.is_symlink()
        if path.parent == out:
            if path.name == "logs" and folder:
                return [
                    entry.relative_to(out).as_posix()
                    for entry in sorted(path.iterdir())
                    if not entry.is_file() or not any(entry.name.startswith(f"{s}.") for s in logs)
                ]
            if path.name.startswith(f"{STEPS_FILE}."):  # steps.json's .tmp, as it is written
                return []
            if path.name in REPORTS and made:  # the report of a run whose steps.json was removed
                return []
        if folder:  # reach/, reach/seed1/: the run's if all in them is
            return [stray for entry in sorted(path.iterdir()) for stray in strays(entry)]
        return [relative]

    foreign = [stray for entry in sorted(out.iterdir()) for stray in strays(entry)]
    if foreign:
        named = ", ".join(foreign[:3]) + (
            f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        )
        raise ReproduceError(
            f"--out {out}: holds {named} but no {STEPS_FILE}, so it is not a folder pps-drake "
            "reproduce made; give an empty or new --out (or the folder of an earlier reproduce "
            "run); nothing was written"
        )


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
        LoadScenario(name)  # a bad file fails here, naming what is wrong
        settings["scenario"] = name
    steps = plan(papers, list(seeds), scale, workers, settings.get("scenario"))

    def refusal(why: str) -> ReproduceError:
        return ReproduceError(f"--out {out}: {why}; wait for that run to end, or use another --out")

    # One run per folder: a second would run the same steps beside the first (refused by
    # each step's own lock, and recorded as failed), and rewrite steps.json and the report.
    with hold_lock(out / ".lock", refusal):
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

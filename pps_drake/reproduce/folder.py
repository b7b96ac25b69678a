"""The folder of a ``reproduce`` run: ``steps.json`` (``StepLog``), each step's log, and
what the run may take as its own (``check_adoptable``): only what its records show it made,
its agent files as its steps left them (``agent_changed``)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from pps_drake.files import write_atomically
from pps_drake.graph.store import GraphFileError, graph_digest, graph_summary
from pps_drake.run_plan import ReproduceError, Step

STEPS_FILE = "steps.json"


def step_log(step: Step, root: Path) -> Path:
    """The step's log, in the run's ``logs/`` folder."""
    return Path(root) / "logs" / (step.key.replace("/", "_") + ".log")


@dataclass
class StepLog:
    """``steps.json``: the run's settings and each step's outcome ("done" or "failed"), wall
    seconds, command and, for a failure, the last lines of its log; for a graph, its summary
    (``graph_summary``), so that the report and a rebuild can do without the file."""

    path: Path
    data: dict = field(default_factory=dict)

    @classmethod
    def open(cls, path: Path, settings: dict) -> StepLog:
        if path.is_dir():
            raise ReproduceError(
                f"{path}: is a folder, where reproduce keeps its steps file; move it away, or "
                "give another --out"
            )
        if path.exists():
            try:
                data = json.loads(path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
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


def _graphs_as_recorded(out: Path, steps: list[Step], done: frozenset[str]) -> None:
    """Raises ReproduceError when a graph that steps.json records built (with its digest)
    is now another graph: one put in its place, perhaps with the step log copied beside it,
    from which the run's later steps would read without a word."""
    log = json.loads((out / STEPS_FILE).read_text(encoding="utf-8")).get("steps", {})
    for step in steps:
        path = out / step.key
        recorded = (log.get(step.key) or {}).get("graph") if step.key in done else None
        if step.args[0] != "build-graph" or not recorded or not path.is_file():
            continue
        try:
            now = graph_digest(path)
        except GraphFileError as e:
            raise ReproduceError(f"--out {out}: {e}; nothing was written") from None
        if now != recorded.get("digest"):
            raise ReproduceError(
                f"--out {out}: {step.key} has digest {now}, not the {recorded.get('digest')} "
                f"its {STEPS_FILE} recorded when step {step.key} built it: it is another graph; "
                "restore the run's graph (or remove it to build it again), or give another "
                "--out; nothing was written"
            )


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
        _graphs_as_recorded(out, steps, done)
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

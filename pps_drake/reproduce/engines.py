"""How a ``reproduce`` run carries out its steps: each one ``pps-drake`` command in its own
process, its log in the run's ``logs/`` and its wall time kept as it runs (``timed_step``),
on this machine (``LocalEngine``) or a Ray cluster (``RayEngine``)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from pps_drake.files import write_atomically
from pps_drake.graph.store import GraphFileError, graph_summary
from pps_drake.reproduce.folder import step_log
from pps_drake.run_plan import ReproduceError, Step


def _end_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """The step's process is killed when the reproduce process dies (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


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
                summary = graph_summary(root / step.key)
            except GraphFileError:
                summary = None
            if summary is not None:
                other = _built_otherwise(step, summary)
                return ("failed", other) if other else ("done", "")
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


def _built_otherwise(step: Step, summary: dict) -> str | None:
    """Why the graph found at a build step's output is not the one the step builds (its
    kind, seed or nodes differ from the step's command), or None: a graph put there by
    hand, or by another command, is not taken for the step's."""
    args = list(step.args)

    def given(flag: str, default):
        return args[args.index(flag) + 1] if flag in args else default

    wanted = {"kind": given("--kind", "sampled"), "seed": int(given("--seed", 0))}
    if "--nodes" in args:
        wanted["nodes"] = int(given("--nodes", 0))
    found = {key: summary.get(key) for key in wanted}
    if found == wanted:
        return None
    return (
        f"{step.key} is there but holds a {found['kind']} graph of seed {found['seed']}"
        + (f" and {found['nodes']} nodes" if "nodes" in wanted else "")
        + f", not the {wanted['kind']} graph of seed {wanted['seed']}"
        + (f" and {wanted['nodes']} nodes" if "nodes" in wanted else "")
        + " that this step builds; move it out of the folder and run again"
    )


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

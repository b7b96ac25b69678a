"""Worker processes end with their parent, however it ends (a killed build's workers
would otherwise wait for work forever, holding their diagrams' memory)."""

import subprocess
import sys
import time
from pathlib import Path


def _stat(pid: int) -> list[str] | None:
    try:
        text = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return None
    return text.rsplit(")", 1)[1].split()  # [state, ppid, ...]


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            stat = _stat(int(entry.name))
            if stat is not None and int(stat[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] != "Z"


def test_a_killed_builds_workers_end_too(tmp_path):
    out = tmp_path / "g.h5"
    command = [sys.executable, "-m", "pps_drake.cli", "build-graph", "--scenario", "grasp"]
    command += ["--kind", "sampled", "--nodes", "400", "--seed", "0", "--workers", "2"]
    build = subprocess.Popen([*command, "--out", str(out)], stderr=subprocess.DEVNULL)
    workers: list[int] = []
    deadline = time.monotonic() + 120
    while len(workers) < 2 and time.monotonic() < deadline and build.poll() is None:
        time.sleep(0.2)
        workers = _children(build.pid)
    assert len(workers) >= 2, "the build started no worker processes"
    time.sleep(2.0)  # the workers are at work
    build.kill()  # SIGKILL: the build cannot shut its pool down
    build.wait()
    deadline = time.monotonic() + 15
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [w for w in workers if _alive(w)], "workers outlived their killed parent"


def test_a_worker_takes_its_commands_drake_log_level(monkeypatch):
    """-q holds back Drake's INFO lines in the worker processes a command starts too."""
    import logging

    from pps_drake.processes import DRAKE_LOG, drake_log_level_of_parent

    monkeypatch.setenv(DRAKE_LOG, "WARNING")
    drake = logging.getLogger("drake")
    before = drake.level
    try:
        drake.setLevel(logging.INFO)
        drake_log_level_of_parent()
        assert drake.level == logging.WARNING
    finally:
        drake.setLevel(before)

"""`pps-drake reproduce`: the chain's order, its report, and a run killed part-way that
finishes without redoing what it had finished."""

import json
import signal
import subprocess
import sys
import time

import pytest

from pps_drake.report.reproduction import write_report
from pps_drake.reproduce import FULL, QUICK, STEPS_FILE, Scale, StepLog, plan, reproduce
from pps_drake.run_plan import ReproduceError

TINY_SETTINGS = dict(grasp_nodes=40, grasp_reach=2, grasp_wrist=1, grasp=1, literal=False)
TINY = Scale("tiny", **TINY_SETTINGS)


def test_each_paper_runs_in_the_order_of_its_prerequisites():
    steps = plan(("reach", "grasp"), [3, 4], FULL)
    keys = [s.key for s in steps]
    assert keys[:3] == [
        "reach/seed3/learning.h5",
        "reach/seed3/exp2_babble",
        "reach/seed3/exp4_reach",
    ]
    # Each sampled graph is built just before the Experiments 6 that run in it (a run
    # stopped between graphs needs none of them again).
    builds = [k for k in keys if k.startswith("reach/seed3/sampled")]
    assert builds == [
        "reach/seed3/sampled_hv.h5",
        "reach/seed3/sampled_literal.h5",
        "reach/seed3/sampled_uniform_exact.h5",
        "reach/seed3/sampled_hv_hull.h5",
    ]
    exp6 = [s for s in steps if s.seed == 3 and "exp6" in s.key and s.args[0] == "experiment"]
    assert len(exp6) == 6
    for s in exp6:
        last_build = [k for k in keys[: keys.index(s.key)] if k in builds][-1]
        assert s.args[s.args.index("--graph") + 1] == last_build
    names = [s.args[1] for s in steps if s.args[0] == "experiment" and s.seed == 3]
    assert names == [
        "babble",
        "reach",
        *["reach-avoid"] * 7,  # Experiment 5, and 6 in each of six sampled graphs
        "grasp-reach",
        "grasp-openness",
        "grasp-wrist",
        "grasp",
        "grasp-place",
    ]
    # Experiment 6 starts from the agent as Experiment 4 left it, not as Experiment 5 did.
    ours = next(s for s in steps if s.key == "reach/seed3/exp6_reach_avoid_sampled")
    assert "reach/seed3/agent_exp6.json" in ours.args
    copy = keys.index("reach/seed3/agent_exp6.json")
    assert (
        keys.index("reach/seed3/exp4_reach")
        < copy
        < keys.index("reach/seed3/exp5_reach_avoid_learning")
    )
    assert all("--trials" not in s.args for s in steps)  # the papers' counts
    assert len(keys) == len(set(keys)) and {s.seed for s in steps} == {3, 4}
    quick = plan(("grasp",), [3], QUICK)
    assert all(s.paper == "grasp" for s in quick)
    assert all("--trials" in s.args for s in quick if s.args[1] in ("grasp-reach", "grasp"))
    assert not any("literal" in s.key or "ablation" in s.key for s in plan(("reach",), [3], QUICK))


def test_a_run_folder_refuses_other_settings(tmp_path):
    log = StepLog.open(tmp_path / STEPS_FILE, {"papers": ["grasp"], "seeds": [1]})
    step = plan(("grasp",), [1], TINY)[0]
    log.record(step, "done", 1.0)
    assert StepLog.open(tmp_path / STEPS_FILE, {"papers": ["grasp"], "seeds": [1]}).done(step.key)
    with pytest.raises(ValueError, match="other settings"):
        StepLog.open(tmp_path / STEPS_FILE, {"papers": ["grasp"], "seeds": [2]})


def _steps(out):
    path = out / STEPS_FILE
    return json.loads(path.read_text())["steps"] if path.exists() else {}


@pytest.mark.slow
def test_a_killed_run_resumes_without_redoing_finished_steps(tmp_path):
    out = tmp_path / "run"
    script = (
        "import json, sys; from pathlib import Path; "
        "from pps_drake.reproduce import Scale, reproduce; "
        "scale = Scale('tiny', **json.loads(sys.argv[2])); "
        "reproduce(Path(sys.argv[1]), ('grasp',), [3], scale, workers=1)"
    )
    first = subprocess.Popen(
        [sys.executable, "-c", script, str(out), json.dumps(TINY_SETTINGS)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 600
    while "grasp/seed3/grasp.h5" not in _steps(out) and time.monotonic() < deadline:
        assert first.poll() is None, "the run ended before its first step was recorded"
        time.sleep(0.5)
    time.sleep(3)  # into the practice's trials
    first.send_signal(signal.SIGKILL)
    first.wait()
    before = _steps(out)
    assert before["grasp/seed3/grasp.h5"]["outcome"] == "done"
    graph = out / "grasp/seed3/grasp.h5"
    built = graph.stat().st_mtime_ns

    report = reproduce(out, ("grasp",), [3], TINY, workers=1, say=lambda _: None)
    after = _steps(out)
    assert graph.stat().st_mtime_ns == built  # not built again
    assert after["grasp/seed3/grasp.h5"] == before["grasp/seed3/grasp.h5"]
    assert after["grasp/seed3/practice"]["outcome"] == "done"
    trials = (out / "grasp/seed3/practice/trials.jsonl").read_text().splitlines()
    assert len(trials) == 1 + 2  # header and the two trials, none twice
    # Every step has an outcome; one that failed names why (no grasp to repeat, say).
    assert set(after) == {s.key for s in plan(("grasp",), [3], TINY)}
    for entry in after.values():
        assert entry["outcome"] == "done" or entry["note"]
    text = report.read_text()
    assert "Reach practice with the Palmar reflex" in text and "pps-drake build-graph" in text
    html = report.with_suffix(".html").read_text()
    assert html.startswith("<!DOCTYPE html>") and "data:image/png;base64," in html

    # Kept without its graph (as results/ keeps a run), the folder still reports it.
    graph.unlink()
    steps = json.loads((out / STEPS_FILE).read_text())
    report = write_report(out, plan(("grasp",), [3], TINY), steps, TINY)
    assert after["grasp/seed3/grasp.h5"]["graph"]["digest"][:12] in report.read_text()


class FakeSteps:
    """Stands in for the steps' processes: a build writes a "graph" holding ``digest``,
    anything else a folder; ``ran`` lists the steps run."""

    def __init__(self, monkeypatch):
        import pps_drake.reproduce.engines as engines
        import pps_drake.reproduce.folder as folder

        self.digest, self.fail, self.ran = "a" * 40, False, []
        monkeypatch.setattr(engines, "timed_step", self.run)
        monkeypatch.setattr(folder, "graph_summary", self.summary)
        monkeypatch.setattr(folder, "graph_digest", lambda path: self.summary(path)["digest"])

    def run(self, step, root):
        from pps_drake.reproduce import step_log

        self.ran.append(step.key)
        log = step_log(step, root)  # as a step's process begins: its log
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text(f"$ {step.command}\n")
        if self.fail:
            return "failed", "killed", 1.0
        if step.args[0] == "build-graph":
            (root / step.key).parent.mkdir(parents=True, exist_ok=True)
            (root / step.key).write_text(self.digest)
        else:
            (root / step.key).mkdir(parents=True, exist_ok=True)
        return "done", "", 1.0

    @staticmethod
    def summary(path):
        from pps_drake.graph.store import GraphFileError

        if not path.exists():
            raise GraphFileError(f"{path}: missing")
        settings = {"kind": "sampled", "seed": 3, "settings": {}, "sampled": {}}
        return {**settings, "digest": path.read_text(), "nodes": 1, "edges": 0, "bytes": 40}


def test_a_run_kept_without_its_graphs_builds_one_again_only_for_a_step_that_reads_it(
    tmp_path, monkeypatch
):
    fake = FakeSteps(monkeypatch)
    out, key, last = tmp_path / "run", "grasp/seed3/grasp.h5", "grasp/seed3/exp3_place"

    def run_again():
        fake.ran.clear()
        reproduce(out, ("grasp",), [3], TINY, workers=1, say=lambda _: None)
        return _steps(out)

    first = run_again()
    assert fake.ran == [s.key for s in plan(("grasp",), [3], TINY)]
    assert first[key]["graph"]["digest"] == "a" * 40
    steps = json.loads((out / STEPS_FILE).read_text())
    del steps["steps"][key]["graph"]  # a run from before graphs' summaries were kept
    (out / STEPS_FILE).write_text(json.dumps(steps))
    assert run_again() == first and fake.ran == []  # read from the file, not built
    (out / key).unlink()
    assert run_again() == first and fake.ran == []  # every reader done: nothing to build

    def forget_last_step():
        steps = json.loads((out / STEPS_FILE).read_text())
        del steps["steps"][last]
        (out / STEPS_FILE).write_text(json.dumps(steps))

    forget_last_step()
    assert run_again() == first and fake.ran == [key, last]  # built again, to the same digest

    (out / key).unlink()
    forget_last_step()
    fake.fail = True  # the rebuild is killed: the graph's summary stays
    again = run_again()
    assert again[key]["outcome"] == "failed" and again[key]["graph"] == first[key]["graph"]
    assert again[last]["outcome"] == "blocked"

    fake.fail, fake.digest = False, "b" * 40  # built to another digest: refused
    again = run_again()
    assert again[key]["outcome"] == "failed" and "restore the graph" in again[key]["note"]
    assert again[key]["graph"] == first[key]["graph"] and again[last]["outcome"] == "blocked"
    assert fake.ran == [key]

    fake.digest = "a" * 40  # the graph the results came from, restored
    (out / key).write_text(fake.digest)
    assert run_again() == first and fake.ran == [key, last]


def test_a_graph_put_in_place_of_the_runs_own_is_refused_and_kept(tmp_path, monkeypatch):
    """Another graph where steps.json records the run's (copied in with the step log, say)
    would feed the run's later steps without a word: refused before anything is written."""
    fake = FakeSteps(monkeypatch)
    out, key = tmp_path / "run", "grasp/seed3/grasp.h5"
    reproduce(out, ("grasp",), [3], TINY, workers=1, say=lambda _: None)
    (out / key).write_text("c" * 40)  # a graph of another digest
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    fake.ran.clear()
    with pytest.raises(ReproduceError, match=f"{key} has digest c{{40}}, not the a{{40}}"):
        reproduce(out, ("grasp",), [3], TINY, workers=1, say=lambda _: None)
    assert fake.ran == []
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.slow
def test_the_ray_engine_gives_the_local_engines_results(tmp_path):
    """Two seeds' grasp chains: one after another locally, at once in a Ray cluster started
    on this machine. The logs carry the graphs' digests, so the graphs are compared too."""
    pytest.importorskip("ray")
    runs = {}
    for engine in ("local", "ray"):
        runs[engine] = tmp_path / engine
        reproduce(runs[engine], ("grasp",), [3, 4], TINY, workers=1, say=lambda _: None,
                  engine=engine)  # fmt: skip
    outcomes = {e: {k: v["outcome"] for k, v in _steps(out).items()} for e, out in runs.items()}
    assert outcomes["ray"] == outcomes["local"]
    for seed in (3, 4):  # the steps compared below ran (a tiny practice meets no grasp to repeat)
        assert outcomes["local"][f"grasp/seed{seed}/grasp.h5"] == "done"
        assert outcomes["local"][f"grasp/seed{seed}/practice"] == "done"
    logs = sorted(p.relative_to(runs["local"]) for p in runs["local"].rglob("trials.jsonl"))
    assert logs, "no experiment of the chain ran"
    for name in logs:
        assert (runs["ray"] / name).read_text() == (runs["local"] / name).read_text(), name
        results = []
        for out in runs.values():
            data = json.loads((out / name.parent / "results.json").read_text())
            data.pop("trials_per_minute")  # wall time
            results.append(data)
        assert results[0] == results[1], name


def test_the_report_says_when_babbling_never_met_the_object(tmp_path):
    """A babble whose moves never touched the object (chance, in a short run) learns its
    thresholds from noise alone: the report says so instead of letting its rates stand."""
    folder = tmp_path / "reach" / "seed5" / "exp2_babble"
    folder.mkdir(parents=True)
    count = {"count": 0, "n": 24, "rate": 0.0}
    bump = {"ground_truth": count, "perceived": count, "paper": None}
    results = {"experiment": "babble", "seed": 5, "trials": 24, "figures": [],
               "metrics": {"bump": bump}}  # fmt: skip
    (folder / "results.json").write_text(json.dumps(results))
    steps = plan(("reach", "grasp"), [5], QUICK)
    log = {"settings": {"papers": ["reach", "grasp"], "seeds": [5], "scale": "quick"}, "steps": {}}
    from pps_drake.report.reproduction import write_report

    text = write_report(tmp_path, steps, log, QUICK).read_text()
    assert "seed 5: no move moved the object in 24 babble moves" in text
    grasp = text.split("Learning to grasp")[1]
    assert grasp.split("\n\n")[1] == "No experiment of this paper has finished yet (Steps, below)."
    assert "finished yet" not in text.split("Learning to grasp")[0]
    results["metrics"]["bump"]["ground_truth"] = {"count": 3, "n": 24, "rate": 0.125}
    (folder / "results.json").write_text(json.dumps(results))
    assert "no move moved" not in write_report(tmp_path, steps, log, QUICK).read_text()


def test_the_report_says_which_cameras_thresholds_were_pooled(tmp_path):
    from pps_drake.report.reproduction import write_report

    folder = tmp_path / "reach" / "seed5" / "exp2_babble"
    folder.mkdir(parents=True)
    count = {"count": 5, "n": 72, "rate": 5 / 72}
    results = {
        "experiment": "babble", "seed": 5, "trials": 72, "figures": [],
        "metrics": {"bump": {"ground_truth": count, "perceived": count, "paper": None}},
        "thresholds": {"camera0": 0.8812, "camera1": 0.9440},
        "thresholds_pooled": {"camera0": "not bimodal"},
        "thresholds_not_learned": {"camera2": "not bimodal"},
    }  # fmt: skip
    (folder / "results.json").write_text(json.dumps(results))
    log = {"settings": {"papers": ["reach"], "seeds": [5], "scale": "quick"}, "steps": {}}
    text = write_report(tmp_path, plan(("reach",), [5], QUICK), log, QUICK).read_text()
    assert (
        "seed 5: change thresholds camera0 0.88 (all cameras pooled), camera1 0.94, "
        "camera2 not learned" in text
    )


def test_the_report_puts_experiment_6_of_every_sampled_graph_in_one_table(tmp_path):
    from pps_drake.report.reproduction import write_report
    from pps_drake.reproduce import exp6_graphs

    graphs = exp6_graphs(FULL)
    assert {(g.sampling, g.swept, g.synchronous) for g in graphs} == {
        (sampling, swept, sync)
        for sampling in ("uniform", "hand-in-view")
        for swept, sync in (("hull", True), ("exact", True), ("exact", False))
    }
    nosync = [s for s in plan(("reach",), [5], FULL) if "--without-synchronous" in s.args]
    assert len(nosync) == 2 and all(s.args[1] == "reach-avoid" for s in nosync)
    for seed in (5, 6):
        for k, g in enumerate(graphs):
            folder = tmp_path / "reach" / f"seed{seed}" / g.out
            folder.mkdir(parents=True)
            rates = {m: {"count": k + 1, "n": 10, "rate": (k + 1) / 10} for m in METRICS}
            metrics = {
                m: {"ground_truth": r, "perceived": r, "paper": 0.9} for m, r in rates.items()
            }
            results = {"experiment": "reach-avoid", "paper_experiment": 6, "scenario": "reach",
                       "seed": seed, "trials": 10, "figures": [], "metrics": metrics}  # fmt: skip
            (folder / "results.json").write_text(json.dumps(results))
    steps = plan(("reach",), [5, 6], FULL)
    log = {"settings": {"papers": ["reach"], "seeds": [5, 6], "scale": "full"}, "steps": {}}
    text = write_report(tmp_path, steps, log, FULL).read_text()
    table = text.split("what each departure adds")[1].split("\n\n")[1].splitlines()
    assert len(table) == 2 + len(graphs)  # header, rule, one row per graph
    # Each row pools its graph's two seeds: graph k has k + 1 of 10 at each.
    for k, row in enumerate(table[2:]):
        assert f"{2 * (k + 1)}/20" in row
    assert "| uniform | hull | no |" in text and "| hand-in-view | exact | yes |" in text


METRICS = ("reach", "avoid", "both")


def test_a_users_workcell_runs_the_papers_chain_in_place_of_the_built_in_one(tmp_path, monkeypatch):
    from pps_drake.workcell.scenario import DumpScenario, LoadScenario, ScenarioError

    scenario = LoadScenario("grasp")
    for camera in scenario.cameras.values():
        camera.X_PB.translation = camera.X_PB.translation + [-0.05, 0.05, 0.0]
    folder = tmp_path / "my cell"  # a space in the path, to be quoted in the commands
    folder.mkdir()
    (folder / "cell.yaml").write_text(DumpScenario(scenario))
    fake, out = FakeSteps(monkeypatch), tmp_path / "run"
    report = reproduce(out, ("grasp",), [3], TINY, 1, lambda _: None, scenario=folder / "cell.yaml")
    steps = _steps(out)
    assert fake.ran == [s.key for s in plan(("grasp",), [3], TINY)]
    for entry in steps.values():
        args = entry["command"].split(" ", 1)[1]
        assert f"--scenario '{folder / 'cell.yaml'}'" in args and "--scenario grasp" not in args
    settings = json.loads((out / STEPS_FILE).read_text())["settings"]
    assert settings["scenario"] == str(folder / "cell.yaml")
    assert f"Workcell: {folder / 'cell.yaml'}" in report.read_text()
    with pytest.raises(ValueError, match="other settings"):  # the same folder, built-in cell
        reproduce(out, ("grasp",), [3], TINY, 1, lambda _: None)
    with pytest.raises(ValueError, match="--paper reach or --paper grasp"):
        reproduce(tmp_path / "both", ("reach", "grasp"), [3], TINY, scenario=folder / "cell.yaml")
    (folder / "bad.yaml").write_text("cameras: {camera0: {width: wide}}\n")
    with pytest.raises(ScenarioError, match="bad.yaml"):
        reproduce(tmp_path / "bad", ("grasp",), [3], TINY, scenario=folder / "bad.yaml")
    with pytest.raises(ValueError, match=r"--scenario reach: key 'cameras' .* no depth camera"):
        reproduce(tmp_path / "rgb", ("grasp",), [3], TINY, scenario="reach")
    assert not (tmp_path / "rgb").exists()  # refused before anything was made


def test_a_steps_wall_time_counts_the_attempts_before_it_was_killed(tmp_path, monkeypatch):
    import pps_drake.reproduce.engines as module

    step = plan(("grasp",), [3], TINY)[-1]
    clock, seen = module.step_clock(step, tmp_path), []
    monkeypatch.setattr(module, "CLOCK_EVERY", 0.05)

    def running(step, root, outcome="done"):
        time.sleep(0.3)
        seen.append(float(clock.read_text()))  # saved while it runs
        return outcome, ""

    monkeypatch.setattr(module, "run_step", running)
    clock.parent.mkdir(parents=True)
    clock.write_text("12.5")  # what a killed attempt saved last
    outcome, _, seconds = module.timed_step(step, tmp_path)
    assert outcome == "done" and 12.8 <= seconds < 14 and 12.5 < seen[0] <= seconds
    assert not clock.exists()  # done: the next run of the step starts from nothing
    monkeypatch.setattr(module, "run_step", lambda s, r: running(s, r, "failed"))
    _, _, failed = module.timed_step(step, tmp_path)
    assert 0.3 <= failed < 1.5 and float(clock.read_text()) == pytest.approx(failed, abs=0.1)


def test_the_report_opens_with_its_verdict_and_folds_fig_3s_table(tmp_path):
    """The first table is the verdict; Fig. 3's openings the paper gives no number for stay
    in its figure, those where it saw no grasp are one row; no copy steps; rounded
    thresholds; the ablation marks ours and the literal graph; a quick run says its rates
    confirm nothing."""
    from pps_drake.report.reproduction import write_report

    folder = tmp_path / "grasp" / "seed5" / "exp1"
    folder.mkdir(parents=True)
    papers = {o: None for o in range(0, 101, 5)} | {o: 0.0 for o in range(0, 70, 5)}
    papers |= {70: 0.17, 100: 1.0}
    metrics = {}
    for o, paper in papers.items():
        count = {"count": int(o >= 90), "n": 4, "rate": int(o >= 90) / 4}
        metrics[f"grasp@{o}"] = {"ground_truth": count, "perceived": count, "paper": paper}
    threshold = {"a": 0.6777285047306705, "fit": "two"}
    results = {"experiment": "grasp-openness", "seed": 5, "trials": 84, "figures": [],
               "metrics": metrics, "threshold": threshold}  # fmt: skip
    (folder / "results.json").write_text(json.dumps(results))
    steps = plan(("reach", "grasp"), [5], FULL)
    assert any(s.command.startswith("cp ") for s in steps)
    log = {"settings": {"papers": ["reach", "grasp"], "seeds": [5], "scale": "full"}, "steps": {}}
    text = write_report(tmp_path, steps, log, FULL).read_text()
    assert text.index("## Verdict") < text.index("|")
    section = text.split("### Experiment 1")[1].split("###")[0]
    assert "grasp at 0-65 % open | 0.0% | 0/56" in section
    assert "grasp at 70 % open" in section and "grasp at 100 % open" in section
    assert "grasp at 90 % open" not in section and "in the figure" in section
    assert "a = 0.68 (two)" in text and "0.6777" not in text
    assert "\n| cp " not in text and "| pps-drake build-graph" in text
    assert "confirm or refute nothing" not in text
    quick = write_report(tmp_path, plan(("grasp",), [5], QUICK), log, QUICK).read_text()
    assert "confirm or refute nothing" in quick
    threshold["a"] = None  # a tiny practice may learn none
    (folder / "results.json").write_text(json.dumps(results))
    assert "a = not learned (two)" in write_report(tmp_path, steps, log, FULL).read_text()


def test_verdict_notes_say_where_a_match_is_thin():
    from pathlib import Path

    from pps_drake.report.verdicts import metric_words, verdict_note

    def gt(count, n):
        return {"ground_truth": {"count": count, "n": n}}

    metrics = {
        "cosine-jacobian.grasp": gt(20, 40),
        "cosine-jacobian.grasp_first": gt(20, 40),
        "cosine-jacobian.struck_table": gt(40, 40),
        "closed-loop.grasp": gt(33, 40),
        "closed-loop.grasp_first": gt(22, 40),
    }
    note = verdict_note("cosine-jacobian.grasp", metrics, [])
    assert note == "one final-edge attempt; struck the table in 40/40"
    assert verdict_note("closed-loop.grasp", metrics, []) == (
        "first attempt 22/40, within its 3 attempts 33/40"
    )
    assert metric_words("closed-loop.grasp") == "closed-loop: grasp (within its attempts)"
    assert metric_words("baseline.grasp") == "baseline: grasp"
    assert verdict_note("baseline.reach", metrics, []) == ""
    runs = [(1, Path("a"), {"naive_bayes": {"examples": 100, "positives": 89}})]
    assert verdict_note("nb_accuracy", {}, runs) == "always naming the majority class: 89.0%"
    assert "perceived 100% by construction" in verdict_note("grasp@100", {}, [(1, Path("b"), {})])
    repeated = [(1, Path("b"), {"measures": {"repeats_per_opening": 3}})]
    assert (
        verdict_note("grasp@100", {}, repeated)
        == "each source grasp re-placed 3 times, a few mm off"
    )

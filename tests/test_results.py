"""Pooling experiment runs across seeds (experiments.results.pool_results, `pps-drake pool`)."""

import json

import numpy as np
import pytest

from pps_drake.cli import main
from pps_drake.experiments.results import (
    cluster_interval,
    judged,
    judged_by_cluster,
    metric,
    pool_results,
    wilson_interval,
)
from pps_drake.report.verdicts import rate_interval, verdict


def _run(seed: int, reach: int, avoid: int, perceived_reach: int, n: int = 50, **extra) -> dict:
    return {
        "experiment": "reach-avoid",
        "paper_experiment": 6,
        "scenario": "reach",
        "seed": seed,
        "trials": n,
        "metrics": {
            "reach": metric(reach, n, perceived_reach, paper=0.90),
            "avoid": metric(avoid, n, paper=0.74),
        },
    } | extra


def test_pooled_counts_add_and_the_interval_brackets_the_rate():
    pooled = pool_results([("a", _run(1, 42, 45, 40)), ("b", _run(2, 46, 44, 47))])
    reach = pooled["metrics"]["reach"]
    assert reach["ground_truth"]["count"] == 88 and reach["ground_truth"]["n"] == 100
    assert reach["perceived"]["count"] == 87
    low, high = reach["ground_truth"]["ci95"]
    assert low < 0.88 < high and 0.0 < low and high < 1.0
    assert reach["paper"] == 0.90
    assert reach["runs"] == {"a": {"seed": 1, "rate": 0.84}, "b": {"seed": 2, "rate": 0.92}}
    assert pooled["runs"] == 2 and pooled["experiment"] == "reach-avoid"


def test_a_metric_judged_both_ways_counts_the_trials_that_agree():
    truth = [True, True, False, False, True]
    seen = [True, False, True, False, True]  # one missed, one imagined: the counts differ by 0
    entry = judged(truth, seen, paper=0.9)
    assert entry["ground_truth"] == {"count": 3, "n": 5, "rate": 0.6}
    assert entry["perceived"]["count"] == 3 and entry["paper"] == 0.9
    assert entry["agreement"] == {"count": 3, "n": 5, "rate": 0.6}
    with pytest.raises(ValueError, match="5 ground-truth outcomes against 4 perceived"):
        judged(truth, seen[:4])
    runs = [
        ("a", {"experiment": "x", "seed": 1, "trials": 5, "metrics": {"m": entry}}),
        (
            "b",
            {"experiment": "x", "seed": 2, "trials": 2, "metrics": {"m": judged([1, 0], [1, 0])}},
        ),
    ]
    pooled = pool_results(runs)["metrics"]["m"]
    assert pooled["agreement"]["count"] == 5 and pooled["agreement"]["n"] == 7
    # Runs recorded before agreement was: the pooled metric does not say.
    assert "agreement" not in pool_results([("c", _run(1, 42, 45, 40))])["metrics"]["reach"]


def test_wilson_interval_against_a_hand_computation():
    # 8 of 10: centre (8 + z²/2) / (10 + z²), half-width z √(p q / n + z² / 4n²) / (1 + z²/n).
    z = 1.959963984540054
    p, n = 0.8, 10
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5 / (1 + z * z / n)
    assert wilson_interval(8, 10) == pytest.approx([centre - half, centre + half])
    assert wilson_interval(0, 10)[0] == pytest.approx(0.0, abs=1e-12)
    assert wilson_interval(0, 0) is None


def test_pooling_refuses_runs_of_another_experiment_by_name():
    exp5 = _run(2, 45, 43, 44, paper_experiment=5)
    with pytest.raises(ValueError, match=r"seed2\.json: paper_experiment 5, but seed1\.json has 6"):
        pool_results([("seed1.json", _run(1, 42, 45, 40)), ("seed2.json", exp5)])
    short = _run(2, 45, 43, 44)
    del short["metrics"]["avoid"]
    with pytest.raises(ValueError, match=r"seed2\.json: no metric 'avoid'"):
        pool_results([("seed1.json", _run(1, 42, 45, 40)), ("seed2.json", short)])


def test_pool_from_the_command_line(tmp_path, capsys):
    paths = []
    for seed, reach in ((1, 42), (2, 46)):
        path = tmp_path / f"seed{seed}" / "results.json"
        path.parent.mkdir()
        path.write_text(json.dumps(_run(seed, reach, 45, reach)))
        paths.append(str(path))
    assert main(["pool", *paths]) == 0
    out = capsys.readouterr().out
    assert "2 runs" in out and "88/100 88%" in out and "1: 84%, 2: 92%" in out
    assert main(["pool", "--json", *paths]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"]["avoid"]["ground_truth"]["count"] == 90
    graph_info = tmp_path / "graph.json"
    graph_info.write_text(json.dumps({"nodes": 9}))
    assert main(["pool", paths[0], str(graph_info)]) == 2
    assert f"{graph_info}: no 'metrics'" in capsys.readouterr().err
    missing = str(tmp_path / "nowhere" / "results.json")
    assert main(["pool", paths[0], missing]) == 2
    assert missing in capsys.readouterr().err


def test_results_say_which_code_made_them(tmp_path):
    """results.json carries the commit of the checkout it ran from (40 hex digits), whether
    tracked files had changed, the versions and the command line."""
    import re

    from pps_drake.experiments.results import write_results
    from pps_drake.provenance import CHECKOUT

    path = write_results(tmp_path, experiment="x", trials=0)
    record = json.loads(path.read_text())["provenance"]
    assert {"commit", "dirty", "package", "drake", "python", "command"} <= set(record)
    assert record["drake"] and record["python"].startswith("3.")
    if (CHECKOUT / ".git").exists():  # run from a checkout, as the tests are
        assert re.fullmatch(r"[0-9a-f]{40}", record["commit"]) and isinstance(record["dirty"], bool)
    else:  # an installed package has no history beside it
        assert record["commit"] is None


def test_an_agents_digest_is_what_it_learned_not_where_it_practised():
    from pps_drake.experiments.results import agent_digest

    def agent(out, sources):
        return {"history": [{"x": out}], "grasp": {"practice": {"out": out, "sources": sources}}}

    assert agent_digest(agent("/a/practice", [1])) == agent_digest(agent("/b/practice", [1]))
    assert agent_digest(agent("/a/practice", [1])) != agent_digest(agent("/a/practice", [2]))


def test_a_cluster_interval_widens_where_a_clusters_trials_share_their_fate():
    # 14 repeats of each of 7 sources; 3 sources always grasp, 4 never: 42 of 98.
    truth = [s < 3 for s in range(7) for _ in range(14)]
    sources = [s for s in range(7) for _ in range(14)]
    entry = judged_by_cluster(truth, truth, sources, "source trajectory")["ground_truth"]
    assert entry["count"] == 42 and entry["n"] == 98
    assert entry["by_cluster"][:4] == [[14, 14], [14, 14], [14, 14], [0, 14]]
    low, high = entry["ci95_cluster"]
    wilson_low, wilson_high = wilson_interval(42, 98)
    assert low < wilson_low and high > wilson_high  # seven clusters are not 98 trials
    assert entry["ci95_cluster"] == cluster_interval(entry["by_cluster"])  # seeded
    # Trials that do not share their fate: about as wide as Wilson's.
    rng = np.random.default_rng(3)
    mixed = list(rng.random(98) < 42 / 98)
    independent = judged_by_cluster(mixed, mixed, sources, "source")["ground_truth"]
    width = independent["ci95_cluster"][1] - independent["ci95_cluster"][0]
    assert 0 < width < 1.4 * (wilson_high - wilson_low)
    # Seven clusters under-spread the bootstrap: the rate is judged by the wider, Wilson's.
    wilson = wilson_interval(independent["count"], 98)
    assert rate_interval(independent | {"ci95": wilson}) == wilson
    # Pooled over two runs, the clusters pool too, and the verdict reads them: a paper's
    # number outside Wilson's interval of the 84 of 196 but inside the clusters' matches.
    run = {"experiment": "grasp-openness", "metrics": {"grasp@100": judged_by_cluster(
        truth, truth, sources, "source trajectory", 0.62)}}  # fmt: skip
    pooled = pool_results([("a", run | {"seed": 1}), ("b", run | {"seed": 2})])
    ground = pooled["metrics"]["grasp@100"]["ground_truth"]
    assert len(ground["by_cluster"]) == 14 and ground["cluster"] == "source trajectory"
    assert ground["ci95"][1] < 0.62 < ground["ci95_cluster"][1]
    assert verdict(ground, 0.62)[0] == "matches"
    assert verdict(ground | {"ci95_cluster": None}, 0.62)[0] == "below"
    # Clusters that all share one rate: the bootstrap has no width; Wilson's still counts.
    same = judged_by_cluster([True] * 98, [True] * 98, sources, "source")["ground_truth"]
    assert same["ci95_cluster"] == [1.0, 1.0]
    assert verdict(same | {"ci95": wilson_interval(98, 98)}, 0.99)[0] == "matches"
    assert cluster_interval([]) is None

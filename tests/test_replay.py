"""``pps-drake replay``: a logged trial run again into an HTML recording that a real headless
browser opens and draws (the robot, the marked path)."""

import base64
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
# A headless Chromium that neither calls home nor needs a GPU (WebGL on SwiftShader).
HEADLESS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=640,480",
    "--virtual-time-budget=1000",  # ms: the scene is loaded; SwiftShader draws slowly
)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
    )


def _screenshot(html, png, profile):
    browser = next((b for b in map(shutil.which, BROWSERS) if b), None)
    if browser is None:
        pytest.skip("no Chromium on this machine (Debian: apt install chromium)")
    args = [browser, *HEADLESS, f"--user-data-dir={profile}", f"--screenshot={png}", html.as_uri()]
    # Into a file: piped, helper processes left behind hold the pipe open; sent to /dev/null,
    # this Chromium never finishes the page.
    with open(png.with_suffix(".log"), "w") as log:
        subprocess.run(args, stdout=log, stderr=subprocess.STDOUT, timeout=180)
    assert png.is_file(), f"{browser} wrote no screenshot of {html}"
    import cv2

    return cv2.imread(str(png))[..., ::-1]  # RGB


@pytest.mark.slow  # a reach trial recorded, then drawn by headless Chromium
def test_a_logged_trial_replays_into_html_that_a_browser_draws(learning_graph_file, tmp_path):
    out = tmp_path / "babble"
    common = ("--scenario", "reach", "--graph", learning_graph_file)
    result = _cli("experiment", "babble", *common, "--agent", tmp_path / "a.json",
                  "--trials", 2, "--seed", 3, "--out", out)  # fmt: skip
    assert result.returncode == 0, result.stderr
    html = tmp_path / "replay" / "trial1.html"
    result = _cli("replay", out, "--trial", 1, "--graph", learning_graph_file, "--html", html)
    assert result.returncode == 0, result.stderr
    assert "agrees with the logged trial" in result.stdout
    assert "http" not in result.stdout + result.stderr  # no server to visit: Meshcat's URL
    assert not (out / "rerun_1.json").exists()  # the experiment's folder is only read
    assert json.loads(html.with_suffix(".json").read_text())["agrees"]
    assert html.stat().st_size > 100_000  # the meshes and the recording are in the file
    # Meshcat's commands are embedded as base64 msgpack: one sets the animation, which an
    # empty recording would leave at about 100 bytes; the trial's frames make it large.
    blobs = map(base64.b64decode, re.findall(r"base64,([A-Za-z0-9+/=]+)", html.read_text()))
    animation = [len(blob) for blob in blobs if b"set_animation" in blob]
    assert animation and animation[0] > 50_000, f"no recorded frames ({animation} bytes)"

    rgb = _screenshot(html, tmp_path / "shot.png", tmp_path / "profile").astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    robot_red = (r > 150) & (g < 60) & (b < 60)  # Baxter's red links
    orange = (r > 180) & (b < 80) & (g > 0.35 * r) & (g < 0.65 * r)  # the path's colour
    assert robot_red.mean() > 0.005, "the robot does not appear"
    assert np.count_nonzero(orange) >= 5, "the marked path does not appear"


def test_replay_names_a_log_it_cannot_run_again(learning_graph_file, tmp_path):
    out = tmp_path / "openness"
    out.mkdir()
    header = {"header": {"experiment": "grasp-openness"}}  # each trial needs the practice's
    (out / "trials.jsonl").write_text(json.dumps(header) + "\n")
    result = _cli("replay", out, "--trial", 0, "--graph", learning_graph_file,
                  "--html", tmp_path / "x.html")  # fmt: skip
    assert result.returncode == 2
    assert "trials.jsonl is a log of 'grasp-openness'" in result.stderr


def test_a_trial_is_found_by_its_number_and_a_gap_is_named(tmp_path):
    from pps_drake.agent.knowledge import AgentFileError
    from pps_drake.experiments.rerun import logged_trial

    records = [{"trial": 0, "x": "a"}, {"trial": 2, "x": "c"}]  # trial 1's record is lost
    assert logged_trial(tmp_path, "reach-avoid", records, 2)["x"] == "c"  # not the 3rd line
    with pytest.raises(AgentFileError, match="has trials 0..2 with gaps, not 1"):
        logged_trial(tmp_path, "reach-avoid", records, 1)
    # A reach re-runs from the agent as the trials before it left it: they must all be there.
    with pytest.raises(AgentFileError, match="lacks a trial before 2"):
        logged_trial(tmp_path, "reach", records, 2)
    assert logged_trial(tmp_path, "babble", [{"edge": 4}, {"edge": 5}], 1) == {"edge": 5}


def test_the_chosen_path_of_each_kind_of_record_is_a_list_of_nodes():
    from pps_drake.experiments.replay import chosen_path

    edges = np.array([[0, 1], [1, 0], [1, 2], [2, 1], [0, 2]])
    assert chosen_path({"edge": 2, "i": 1, "j": 2}, edges) == [1, 2]  # a babble move
    assert chosen_path({"start_node": 0, "plan": [0, 2]}, edges) == [0, 1, 2]  # edge rows
    assert chosen_path({"start_node": 2, "plan": []}, edges) == [2]  # planned nothing
    grasp = {"plan": {"path": [0, 1], "n_f": 2, "q_final": None}}
    assert chosen_path(grasp, edges) == [0, 1, 2]

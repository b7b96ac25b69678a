"""`pps-drake sim` end to end, as a user runs it."""

import subprocess
import sys

import cv2
import numpy as np
import pytest


def _sim(*args):
    return subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", "sim", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_sim_reach_writes_three_color_pngs(tmp_path):
    result = _sim("--scenario", "reach", "--duration", "2", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    pngs = sorted(tmp_path.glob("*.png"))
    assert [p.name for p in pngs] == [f"camera{i}_color.png" for i in range(3)]
    for path in pngs:
        image = cv2.imread(str(path))
        assert image.shape == (120, 160, 3)
        assert image.std() > 10  # a scene, not a blank frame


def test_sim_grasp_writes_color_and_depth(tmp_path):
    result = _sim("--scenario", "grasp", "--duration", "2", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    color = cv2.imread(str(tmp_path / "camera0_color.png"))
    depth = cv2.imread(str(tmp_path / "camera0_depth.png"), cv2.IMREAD_UNCHANGED)
    assert color.shape == (120, 160, 3)
    assert depth.shape == (120, 160) and depth.dtype == np.uint16
    valid = depth[(depth > 0) & (depth < 65535)]  # Drake's 16-bit convention: 65535 too far
    assert 500 < np.median(valid) < 3500  # millimetres: the table and arm are 0.5-3.5 m away
    view = cv2.imread(str(tmp_path / "camera0_depth_view.png"), cv2.IMREAD_UNCHANGED)
    assert view.dtype == np.uint8 and view.shape == (120, 160) and view.max() == 255


def test_depth_too_far_and_too_close_keep_drakes_16_bit_codes():
    from pps_drake.workcell.sim import depth_millimetres

    depth = np.array([[0.0, 1.2345, np.inf, 70.0]], np.float32)
    assert depth_millimetres(depth).tolist() == [[0, 1234, 65535, 65535]]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--scenario", "kitchen"], ["unknown scenario 'kitchen'"]),
        (["--set", "objects: {teapot: {}}"], ["objects.teapot.model"]),
    ],
)
def test_sim_reports_bad_scenarios(tmp_path, args, words):
    result = _sim(*args, "--out", str(tmp_path))
    assert result.returncode == 2
    for word in words:
        assert word in result.stderr
    assert "Traceback" not in result.stderr


def test_the_version_names_drake_and_python_and_the_module_runs_as_the_command():
    from pps_drake import __version__

    result = subprocess.run(
        [sys.executable, "-m", "pps_drake", "--version"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"pps-drake {__version__} (drake 1.")
    assert "Python 3.12" in result.stdout


def test_every_option_with_a_default_names_it_in_help():
    """Each subcommand's options that have a default say it in --help."""
    import argparse

    from pps_drake.cli import build_parser
    from pps_drake.commands.args import HelpFormatter

    def parsers(parser, name=""):  # every command's parser, experiment NAME's too
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub_name, sub in action.choices.items():
                    yield f"{name} {sub_name}".strip(), sub
                    yield from parsers(sub, f"{name} {sub_name}".strip())

    named = 0
    for name, sub in parsers(build_parser()):
        formatter = HelpFormatter(name)
        for action in sub._actions:
            hidden = action.help == argparse.SUPPRESS
            if action.default in (None, False, argparse.SUPPRESS) or not action.help or hidden:
                continue
            assert "default" in formatter._get_help_string(action), (name, action.dest)
            named += 1
    assert named >= 8  # --scenario, --duration, --kind, --seed, --method, --paper, ...


@pytest.mark.slow
def test_quiet_and_verbose_set_what_a_command_says(tmp_path):
    """A command's messages go through logging: -q leaves only warnings and errors, -v adds
    the details (a build's stage times), before or after the command's name."""
    out = str(tmp_path / "g.h5")
    build = ["build-graph", "--kind", "learning", "--swept", "none", "--out"]
    quiet = subprocess.run(
        [sys.executable, "-m", "pps_drake", "-q", *build, str(tmp_path / "quiet.h5")],
        capture_output=True,
        text=True,
    )
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stderr == "" and quiet.stdout == ""
    loud = subprocess.run(
        [sys.executable, "-m", "pps_drake", *build, out, "-v"], capture_output=True, text=True
    )
    assert loud.returncode == 0, loud.stderr
    assert f"wrote {out}: 9 nodes" in loud.stderr and "stage" in loud.stderr

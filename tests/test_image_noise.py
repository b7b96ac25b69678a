"""Image noise on the workcell's cameras: real renders, never bit-identical, reproducible."""

import numpy as np

from pps_drake.workcell.scenario import LoadScenario
from pps_drake.workcell.workcell import FixDefaultCommands, MakeWorkcell


def _images(overrides, times, port="camera0.rgb_image"):
    scenario = LoadScenario("grasp", overrides=overrides)
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    images = []
    for t in times:
        context.SetTime(t)
        images.append(np.array(workcell.GetOutputPort(port).Eval(context).data))
    return images


def test_noise_is_on_by_default_and_changes_every_frame():
    assert LoadScenario("reach").image_noise.enabled and LoadScenario("grasp").image_noise.enabled
    a, b = _images(None, [0.0, 0.1])
    clean_a, clean_b = _images("image_noise: {enabled: false}", [0.0, 0.1])
    assert np.array_equal(clean_a, clean_b)  # the scene itself did not change
    assert not np.array_equal(a, b)
    difference = np.abs(a[..., :3].astype(int) - clean_a[..., :3])
    assert 1.0 < difference.mean() < 8.0  # noise, not a different picture


def test_same_seed_same_noise_other_seed_other_noise():
    (a,) = _images("image_noise: {seed: 3}", [0.2])
    (b,) = _images("image_noise: {seed: 3}", [0.2])
    (c,) = _images("image_noise: {seed: 4}", [0.2])
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_depth_noise_and_dropout():
    (noisy,) = _images("image_noise: {depth_dropout: 0.05}", [0.0], "camera0.depth_image")
    (clean,) = _images("image_noise: {enabled: false}", [0.0], "camera0.depth_image")
    valid = np.isfinite(clean) & (clean > 0)
    dropped = valid & (noisy == 0)
    assert 0.03 < dropped.sum() / valid.sum() < 0.07
    kept = valid & (noisy > 0)
    error = noisy[kept] - clean[kept]
    assert 0.001 < error.std() < 0.004
    assert np.array_equal(np.isinf(noisy), np.isinf(clean))

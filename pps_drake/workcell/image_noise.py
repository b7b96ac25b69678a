"""Camera image noise, so that "unchanged" never means bit-identical (reach paper §II.C:
changes must be "insufficiently explained by noise" to count)."""

from __future__ import annotations

import zlib

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from pps_drake.workcell.callbacks import weak
from pps_drake.workcell.scenario import ImageNoiseConfig


class ImageNoise(LeafSystem):
    """Adds ``ImageNoiseConfig`` noise to one camera's colour and (optionally) depth image.

    Inputs ``rgb_image`` (ImageRgba8U) and, with ``depth=True``, ``depth_image``
    (ImageDepth32F); outputs of the same names and types.
    """

    def __init__(self, config: ImageNoiseConfig, camera: str, width: int, height: int, depth: bool):
        super().__init__()
        self._config = config
        self._camera_key = zlib.crc32(camera.encode())
        self._rgb_in = self.DeclareAbstractInputPort(
            "rgb_image", _abstract(ImageRgba8U(width, height))
        )
        self.DeclareAbstractOutputPort(
            "rgb_image", lambda: _abstract(ImageRgba8U(width, height)), weak(self._calc_rgb)
        )
        if depth:
            self._depth_in = self.DeclareAbstractInputPort(
                "depth_image", _abstract(ImageDepth32F(width, height))
            )
            self.DeclareAbstractOutputPort(
                "depth_image",
                lambda: _abstract(ImageDepth32F(width, height)),
                weak(self._calc_depth),
            )

    def _rng(self, context: Context, stream: int) -> np.random.Generator:
        microseconds = int(round(context.get_time() * 1e6))
        return np.random.default_rng([self._config.seed, self._camera_key, stream, microseconds])

    def _calc_rgb(self, context: Context, output) -> None:
        image = self._rgb_in.Eval(context)
        out = output.get_mutable_value()
        out.resize(image.width(), image.height())
        rgb = image.data[..., :3].astype(np.float32)
        rng = self._rng(context, 0)
        gain = 1.0 + self._config.brightness_jitter * rng.standard_normal()
        noisy = rgb * gain + self._config.rgb_sigma * rng.standard_normal(rgb.shape)
        out.mutable_data[..., :3] = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        out.mutable_data[..., 3] = image.data[..., 3]

    def _calc_depth(self, context: Context, output) -> None:
        image = self._depth_in.Eval(context)
        out = output.get_mutable_value()
        out.resize(image.width(), image.height())
        depth = image.data.astype(np.float32)
        rng = self._rng(context, 1)
        noisy = depth + self._config.depth_sigma * rng.standard_normal(depth.shape)
        noisy[rng.random(depth.shape) < self._config.depth_dropout] = 0.0
        # Keep the camera's own "no return" codes (0 and inf) as they were.
        noisy = np.where(np.isfinite(depth) & (depth > 0), noisy, depth)
        out.mutable_data[:] = noisy.astype(np.float32)


def _abstract(image) -> AbstractValue:
    return AbstractValue.Make(image)

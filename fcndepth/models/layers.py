"""Small layers shared by the FCN zoo: strided 3×3 convolution blocks, transposed-convolution upsamplers,
the log-depth output head, and the input check every model runs.

The depth parametrisation (one place, used by every FCN):

    log_depth = log(min_depth_m) + sigmoid(z) · (log(max_depth_m) − log(min_depth_m))
    depth     = exp(log_depth)

so the output is always inside (min_depth_m, max_depth_m), an untrained network (z ≈ 0) predicts the
geometric mean sqrt(min · max), and the log-RMSE loss acts on a quantity the head produces linearly
(up to the sigmoid). The head runs in float32 even under bf16 autocast: a bf16 sigmoid has 8 significand
bits (steps up to 0.004), which over the ln(400) ≈ 6 range of log depth would be a 2 % depth quantisation.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError


class ReLU(nn.ReLU):
    """``nn.ReLU`` (in place by default) with a faster path for bfloat16 inference on the CPU.

    A bfloat16 value is negative exactly when its sign bit is set, that is when its 16 bits read as an int16 are
    negative, so clamping those int16 at 0 is ReLU: 2.8 ms against 18 ms for torch's bfloat16 ``relu_`` on 24 M
    values (a 56 x 32 x 64 x 208 activation of the sweep) on this project's 2-core CPU, where the bfloat16 ReLUs
    took 0.8 of a model's 2.7 ms a frame. It is taken on a CPU bfloat16 tensor that records no gradient, outside
    tracing and export; the results are torch's, except that -0.0 becomes +0.0 and a NaN with its sign bit set
    becomes 0 (tests/models/test_layers.py). Every other case is ``nn.ReLU``'s.
    """

    def __init__(self, inplace: bool = True) -> None:
        super().__init__(inplace=inplace)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.jit.is_scripting():
            return torch.nn.functional.relu(x, inplace=self.inplace)
        return self._eager(x)

    @torch.jit.unused
    def _eager(self, x: torch.Tensor) -> torch.Tensor:
        if (x.dtype == torch.bfloat16 and x.device.type == "cpu"
                and not (torch.is_grad_enabled() and x.requires_grad)
                and not torch.jit.is_tracing() and not torch.onnx.is_in_onnx_export()):
            out = x if self.inplace else x.clone()
            out.view(torch.int16).clamp_min_(0)
            return out
        return torch.nn.functional.relu(x, inplace=self.inplace)


def conv3x3_relu(in_channels: int, out_channels: int, stride: int) -> nn.Sequential:
    """Return a 3×3 convolution (padding 1, the given stride) followed by ReLU."""
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size=3, stride=stride, padding=1),
        ReLU(inplace=True),
    )


def upconv(in_channels: int, out_channels: int, factor: int) -> nn.ConvTranspose2d:
    """Return a transposed convolution that multiplies H and W exactly by ``factor`` (2 or 4).

    The kernel is ``2 · factor`` with stride ``factor`` and padding ``factor / 2``, so the output size is
    exactly ``factor · input`` and every output pixel receives the same number of kernel taps (kernel
    divisible by stride: no checkerboard pattern from uneven overlap).
    """
    if factor not in (2, 4):
        raise ConfigError(f"upconv factor: expected 2 or 4, got {factor}")
    return nn.ConvTranspose2d(in_channels, out_channels, kernel_size=2 * factor, stride=factor, padding=factor // 2)


def check_depth_range(min_depth_m: float, max_depth_m: float, owner: str) -> tuple[float, float]:
    """Return ``(min_depth_m, max_depth_m)`` as floats after checking ``0 < min < max``.

    Raises:
        ConfigError: if the range is empty or not positive.
    """
    lo, hi = float(min_depth_m), float(max_depth_m)
    if not (0.0 < lo < hi and math.isfinite(hi)):
        raise ConfigError(f"{owner}: need 0 < min_depth_m < max_depth_m (finite), got {lo} and {hi}")
    return lo, hi


class LogDepthHead(nn.Module):
    """Map an unbounded score ``z`` to depth in metres inside (min_depth_m, max_depth_m) (see module docstring).

    Args:
        min_depth_m: the nearest depth the head can output.
        max_depth_m: the farthest depth the head can output.

    Shape:
        - Input: (B, 1, H, W), any float dtype.
        - Output: (B, 1, H, W), float32 metres (float64 for float64 input).
    """

    def __init__(self, min_depth_m: float, max_depth_m: float) -> None:
        super().__init__()
        lo, hi = check_depth_range(min_depth_m, max_depth_m, "LogDepthHead")
        self.log_min = math.log(lo)
        self.log_range = math.log(hi) - math.log(lo)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """Return depth in metres for the scores ``z`` (float32, or float64 for float64 scores)."""
        if z.dtype != torch.float64:
            z = z.float()
        return torch.exp(self.log_min + torch.sigmoid(z) * self.log_range)

    def inverse(self, depth_m: torch.Tensor) -> torch.Tensor:
        """Return the score ``z`` whose depth is ``depth_m`` (strictly inside the range)."""
        s = (torch.log(depth_m.double()) - self.log_min) / self.log_range
        return torch.log(s) - torch.log1p(-s)


def checks_enabled() -> bool:
    """Return False while TorchScript compiles or a tracer / exporter records the forward pass.

    Input checks are Python-side control flow on shapes; they run in eager mode (where bad input comes
    from users) and stay out of exported graphs, whose input shape is fixed or declared at export.
    """
    if torch.jit.is_scripting() or torch.jit.is_tracing():
        return False
    # torch.compiler.is_compiling appeared in torch 2.3; the project allows 2.2.
    is_compiling = getattr(torch.compiler, "is_compiling", None)
    return not (is_compiling is not None and is_compiling())


def check_model_input(x: torch.Tensor, in_channels: int, multiple: int, owner: str) -> None:
    """Raise ShapeError unless ``x`` is (B, in_channels, H, W) with H and W multiples of ``multiple``.

    Raises:
        ShapeError: on another rank, channel count, or an H / W the network cannot divide evenly.
    """
    check_shape(x, ["B", in_channels, "H", "W"], f"{owner} input")
    if not x.is_floating_point():
        raise ShapeError(f"{owner} input: expected a float tensor, got dtype {x.dtype}")
    h, w = x.shape[-2:]
    if h % multiple or w % multiple:
        near_h, near_w = (max(multiple, round(s / multiple) * multiple) for s in (h, w))
        raise ShapeError(
            f"{owner} input: H and W must be multiples of {multiple} (the network downsamples ×{multiple}), "
            f"got H={h}, W={w}; resize or crop the frames, e.g. to {near_h}×{near_w}"
        )

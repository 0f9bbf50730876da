"""The bfloat16 ReLU of CPU inference, swapped into a model at its preparation instead of living in it.

A bfloat16 value is negative exactly when its sign bit is set, that is when its 16 bits read as an int16 are
negative, so clamping those int16 at 0 is ReLU, and on the CPU a much cheaper one than torch's bfloat16
``relu_`` (docs/performance.md, "bf16 ReLU"). The models keep ``nn.ReLU``; :func:`swap_relu` replaces it by
:class:`Bf16ReLU`, and :func:`fcndepth.inference.prepare_model` (with the trainer, through
:func:`fcndepth.inference.apply_precision`) and the eager and compiled bf16 backends of
:mod:`fcndepth.speed.backends` call it. State dicts do not change: a ReLU has no parameters and keeps its name.

The bit path is taken on a CPU bfloat16 tensor that records no gradient, outside scripting, tracing and export;
its results are torch's, except that -0.0 becomes +0.0 and a NaN with its sign bit set becomes 0
(tests/speed/test_relu.py). Every other case is ``nn.ReLU``'s.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def _bits_eligible(x: torch.Tensor) -> bool:
    """Return True where the int16 clamp may replace torch's ReLU (see the module docstring)."""
    return (x.dtype == torch.bfloat16 and x.device.type == "cpu"
            and not (torch.is_grad_enabled() and x.requires_grad)
            and not torch.jit.is_tracing() and not torch.onnx.is_in_onnx_export())


def _relu_bf16_bits(x: torch.Tensor, inplace: bool) -> torch.Tensor:
    """Return ReLU of the bfloat16 ``x`` by clamping its bits, read as int16, at 0."""
    out = x if inplace else x.clone()
    out.view(torch.int16).clamp_min_(0)
    return out


class Bf16ReLU(nn.ReLU):
    """``nn.ReLU`` that clamps the bits of CPU bfloat16 inference activations (see the module docstring).

    Args:
        inplace: as ``nn.ReLU``'s.

    Shape:
        - Input: any shape.
        - Output: the input's shape and dtype.

    Example:
        >>> x = torch.tensor([-1.5, 0.0, 2.0], dtype=torch.bfloat16)
        >>> with torch.no_grad():
        ...     Bf16ReLU(inplace=False)(x).tolist()
        [0.0, 0.0, 2.0]
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return ReLU of ``x`` (in place when ``inplace``)."""
        if torch.jit.is_scripting():
            return F.relu(x, inplace=self.inplace)
        return self._eager(x)

    @torch.jit.unused
    def _eager(self, x: torch.Tensor) -> torch.Tensor:
        if _bits_eligible(x):
            return _relu_bf16_bits(x, self.inplace)
        return F.relu(x, inplace=self.inplace)


def swap_relu(model: nn.Module) -> nn.Module:
    """Return ``model`` with every ``nn.ReLU`` submodule replaced by a :class:`Bf16ReLU` of the same ``inplace``.

    The model is changed in place (as ``model.to`` and ``model.eval`` change it) and returned; swapping twice
    changes nothing. Only submodules are swapped: a bare ``nn.ReLU`` passed as ``model`` comes back as it is.
    """
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, nn.ReLU) and not isinstance(child, Bf16ReLU):
                setattr(parent, name, Bf16ReLU(inplace=child.inplace))
    return model

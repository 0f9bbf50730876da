"""Photometric corruptions: the paper's darkening, brightness (ImageNet-C, HSV value shift), contrast, gamma.

Every parameter is a float or a (B,) tensor (one value per image); outputs are clamped to [0, 1]. Without a
gradient to record on the CPU, darkening, gamma and contrast run in place in one output buffer
(:mod:`fcndepth.augment._cpu.photometric`).
"""

from __future__ import annotations

import torch
from kornia.enhance import adjust_gamma
from torch import nn

from fcndepth.augment._cpu import photometric as _cpu
from fcndepth.augment._cpu.fused import eligible as _cpu_eligible
from fcndepth.augment.params import check_layout, check_range, per_sample
from fcndepth.checks import check_image


def darken(image: torch.Tensor, gain: float | torch.Tensor, gamma: float | torch.Tensor) -> torch.Tensor:
    """Return ``gain * image ** gamma``: the paper's imadjust-style darkening (paper: gain 0.4, gamma 1.5).

    MATLAB's ``imadjust(I, [0 1], [0 gain], gamma)`` maps ``[0, 1]`` to ``[0, gain]`` through ``in ** gamma``;
    "max contrast 0.4" in the paper is that upper output limit. Computed by kornia's ``adjust_gamma`` where a
    gradient is recorded or off the CPU; otherwise in place in one fresh buffer
    (:mod:`fcndepth.augment._cpu.photometric`), within 2e-7 of it.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        gain: output maximum in [0, 1], float or (B,).
        gamma: exponent > 0, float or (B,).

    Returns:
        (B, 3, H, W) darkened image.

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a gain outside [0, 1] or a gamma below 1e-6.

    Example:
        >>> darken(torch.full((1, 3, 2, 2), 0.25), 0.4, 1.5)[0, 0, 0, 0].item()
        0.05000000074505806
    """
    check_layout(image, "image")
    b = image.shape[0]
    g = per_sample(gain, b, image, "gain", 0.0, 1.0)
    e = per_sample(gamma, b, image, "gamma", 1e-6)
    if _cpu_eligible(image, gain, gamma):
        return _cpu.darken(image, g, e)
    check_image(image, "image")
    return adjust_gamma(image, e.view(b), g.view(b))


def gamma_correct(image: torch.Tensor, gamma: float | torch.Tensor) -> torch.Tensor:
    """Return ``image ** gamma`` (kornia's ``adjust_gamma``); gamma > 1 darkens mid-tones, < 1 brightens them.

    As :func:`darken`, computed in place where no gradient is recorded on the CPU.

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a gamma below 1e-6.
    """
    check_layout(image, "image")
    b = image.shape[0]
    e = per_sample(gamma, b, image, "gamma", 1e-6)
    if _cpu_eligible(image, gamma):
        return _cpu.gamma_correct(image, e)
    check_image(image, "image")
    return adjust_gamma(image, e.view(b))


def brightness(image: torch.Tensor, delta: float | torch.Tensor) -> torch.Tensor:
    """Return ``image`` with its HSV value shifted by ``delta`` at constant hue and saturation (ImageNet-C).

    ImageNet-C converts to HSV, adds ``delta`` to V, clips and converts back. With hue and saturation fixed, RGB
    is proportional to V, so this is ``image * clip(V + delta, 0, 1) / V`` with ``V = max(R, G, B)``; black pixels
    (V = 0, grey) become ``clip(delta, 0, 1)`` in every channel.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        delta: value shift in [-1, 1], float or (B,).
    """
    check_image(image, "image")
    d = per_sample(delta, image.shape[0], image, "delta", -1.0, 1.0)
    value = image.amax(1, keepdim=True)
    new_value = (value + d).clamp(0.0, 1.0)
    black = value <= 0
    scale = new_value / torch.where(black, torch.ones_like(value), value)
    return torch.where(black, new_value.expand_as(image), image * scale).clamp(0.0, 1.0)


def contrast(image: torch.Tensor, factor: float | torch.Tensor) -> torch.Tensor:
    """Return ``(image - mean) * factor + mean`` clipped, with the per-image, per-channel mean (ImageNet-C).

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        factor: contrast factor >= 0 (1 = identity, 0 = flat mean image), float or (B,).

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a negative factor.
    """
    check_layout(image, "image")
    f = per_sample(factor, image.shape[0], image, "factor", 0.0)
    if _cpu_eligible(image, factor):
        return _cpu.contrast(image, f)
    check_image(image, "image")
    mean = image.mean(dim=(-2, -1), keepdim=True)
    return ((image - mean) * f + mean).clamp(0.0, 1.0)


class Darken(nn.Module):
    """Module form of :func:`darken`."""

    def __init__(self, gain: float, gamma: float) -> None:
        super().__init__()
        self.gain = check_range(gain, "gain", 0.0, 1.0)
        self.gamma = check_range(gamma, "gamma", 0.0, low_open=True)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return darken(image, self.gain, self.gamma)


class GammaCorrect(nn.Module):
    """Module form of :func:`gamma_correct`."""

    def __init__(self, gamma: float) -> None:
        super().__init__()
        self.gamma = check_range(gamma, "gamma", 0.0, low_open=True)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return gamma_correct(image, self.gamma)


class Brightness(nn.Module):
    """Module form of :func:`brightness`."""

    def __init__(self, delta: float) -> None:
        super().__init__()
        self.delta = check_range(delta, "delta", -1.0, 1.0)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return brightness(image, self.delta)


class Contrast(nn.Module):
    """Module form of :func:`contrast`."""

    def __init__(self, factor: float) -> None:
        super().__init__()
        self.factor = check_range(factor, "factor", 0.0)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return contrast(image, self.factor)

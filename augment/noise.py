"""Sensor noise: Gaussian noise, shot (Poisson) noise, and low light (darkening plus Poisson-Gaussian noise).

Every draw comes from the ``generator`` passed in; noise is independent per image. Outputs are clipped to [0, 1].
"""

from __future__ import annotations

import torch
from torch import nn

from fcndepth.augment._cpu import noise as _cpu
from fcndepth.augment._cpu.fused import eligible as _cpu_eligible
from fcndepth.augment.params import check_range, per_sample, poisson, randn
from fcndepth.augment.photometric import darken
from fcndepth.checks import check_image


def gaussian_noise(
    image: torch.Tensor, sigma: float | torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Return ``clip(image + sigma * N(0, 1))`` (ImageNet-C's Gaussian noise).

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        sigma: noise standard deviation in [0, 1] (image units), float or (B,).
        generator: source of the draws.
    """
    check_image(image, "image")
    s = per_sample(sigma, image.shape[0], image, "sigma", 0.0, 1.0)
    return (image + s * randn(tuple(image.shape), image, generator)).clamp(0.0, 1.0)


def shot_noise(
    image: torch.Tensor, photons: float | torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Return ``clip(Poisson(image * photons) / photons)`` (ImageNet-C's shot noise).

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        photons: expected photon count at intensity 1 (lower = noisier), > 0, float or (B,).
        generator: source of the draws.
    """
    check_image(image, "image")
    lam = per_sample(photons, image.shape[0], image, "photons", 1e-6)
    if _cpu_eligible(image, photons):
        return _cpu.shot_noise(image, lam, generator)
    return (poisson(image * lam, generator) / lam).clamp(0.0, 1.0)


def low_light(
    image: torch.Tensor,
    gain: float | torch.Tensor,
    gamma: float | torch.Tensor,
    photons: float | torch.Tensor,
    read_noise: float | torch.Tensor,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Return a low-light exposure: :func:`~fcndepth.augment.photometric.darken` plus Poisson-Gaussian noise.

    ``out = clip(Poisson(photons * gain * in ** gamma) / photons + read_noise * N(0, 1))``: photon (shot) noise
    on the dimmed signal plus signal-independent read noise, the usual two-parameter sensor model.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        gain: output maximum of the darkening, in [0, 1].
        gamma: exponent of the darkening, > 0.
        photons: photon count at intensity 1 of the undarkened scale, > 0.
        read_noise: standard deviation of the additive read noise (image units), >= 0.
        generator: source of the draws.
    """
    dark = darken(image, gain, gamma)
    b = image.shape[0]
    lam = per_sample(photons, b, image, "photons", 1e-6)
    sd = per_sample(read_noise, b, image, "read_noise", 0.0, 1.0)
    if _cpu_eligible(dark, photons, read_noise):
        return _cpu.low_light(dark, lam, sd, generator)
    noisy = poisson(dark * lam, generator) / lam + sd * randn(tuple(image.shape), image, generator)
    return noisy.clamp(0.0, 1.0)


class GaussianNoise(nn.Module):
    """Module form of :func:`gaussian_noise`."""

    def __init__(self, sigma: float) -> None:
        super().__init__()
        self.sigma = check_range(sigma, "sigma", 0.0, 1.0)

    def forward(self, image: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        return gaussian_noise(image, self.sigma, generator)


class ShotNoise(nn.Module):
    """Module form of :func:`shot_noise`."""

    def __init__(self, photons: float) -> None:
        super().__init__()
        self.photons = check_range(photons, "photons", 0.0, low_open=True)

    def forward(self, image: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        return shot_noise(image, self.photons, generator)


class LowLight(nn.Module):
    """Module form of :func:`low_light`."""

    def __init__(self, gain: float, gamma: float, photons: float, read_noise: float) -> None:
        super().__init__()
        self.gain = check_range(gain, "gain", 0.0, 1.0)
        self.gamma = check_range(gamma, "gamma", 0.0, low_open=True)
        self.photons = check_range(photons, "photons", 0.0, low_open=True)
        self.read_noise = check_range(read_noise, "read_noise", 0.0, 1.0)

    def forward(self, image: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        return low_light(image, self.gain, self.gamma, self.photons, self.read_noise, generator)

"""Shot noise and low light with their divisions, sums and clips in place on the draws (:mod:`.fused`'s predicate).

The same draws in the same order and the same arithmetic as the plain path, bit for bit; only the image-sized
temporaries are gone.
"""

from __future__ import annotations

import torch

from fcndepth.augment.params import poisson, randn


def shot_noise(image: torch.Tensor, photons: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Return ``clip(Poisson(image * photons) / photons)`` for a checked image and (B, 1, 1, 1) ``photons``."""
    return poisson(image.detach() * photons, generator).div_(photons).clamp_(0.0, 1.0)


def low_light(dark: torch.Tensor, photons: torch.Tensor, read_noise: torch.Tensor,
              generator: torch.Generator | None) -> torch.Tensor:
    """Return ``clip(Poisson(dark * photons) / photons + read_noise * N(0, 1))``, overwriting ``dark``.

    Args:
        dark: the freshly darkened (B, 3, H, W) batch, which this takes over as a buffer.
        photons, read_noise: (B, 1, 1, 1) per-image photon count and read-noise standard deviation.
        generator: source of the draws (the Poisson draws first, then the Gaussian ones).
    """
    noisy = poisson(dark.mul_(photons), generator).div_(photons)
    return noisy.add_(randn(tuple(dark.shape), dark, generator).mul_(read_noise)).clamp_(0.0, 1.0)

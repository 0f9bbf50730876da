"""Darkening, gamma and contrast on the in-place engine (:mod:`.fused`): one fresh buffer, every step in place.

The predicate is :func:`.fused.eligible`. Each image's [0, 1] range is checked just before its steps
(:func:`.fused.map_checked`).
"""

from __future__ import annotations

import torch

from fcndepth.augment._cpu.fused import map_checked, power_into


def darken(image: torch.Tensor, gain: torch.Tensor, gamma: torch.Tensor) -> torch.Tensor:
    """Return kornia's ``clip(gain * image ** gamma)`` (within 2e-7) for (B, 1, 1, 1) ``gain`` and ``gamma``.

    Raises:
        ShapeError: for values outside [0, 1], checked image by image in the same pass.
    """
    b = image.shape[0]
    return _power(image, gamma.view(b).tolist(), gain.view(b).tolist())


def gamma_correct(image: torch.Tensor, gamma: torch.Tensor) -> torch.Tensor:
    """Return kornia's ``clip(image ** gamma)`` (within 2e-7) for a (B, 1, 1, 1) ``gamma``.

    Raises:
        ShapeError: for values outside [0, 1], checked image by image in the same pass.
    """
    return _power(image, gamma.view(image.shape[0]).tolist(), None)


def _power(image: torch.Tensor, gamma: list[float], gain: list[float] | None) -> torch.Tensor:
    def step(x: torch.Tensor, out: torch.Tensor, i: int, peak: torch.Tensor) -> None:
        power_into(x, gamma[i], out)
        if gain is not None:
            out.mul_(gain[i])
        out.clamp_(0.0, 1.0)

    return map_checked(image, step)


def contrast(image: torch.Tensor, factor: torch.Tensor) -> torch.Tensor:
    """Return ``clip((image - mean) * factor + mean)`` bit for bit as the plain path, for a (B, 1, 1, 1) ``factor``.

    Raises:
        ShapeError: for values outside [0, 1], checked image by image in the same pass.
    """
    def step(x: torch.Tensor, out: torch.Tensor, i: int, peak: torch.Tensor) -> None:
        mean = x.mean(dim=(-2, -1), keepdim=True)
        torch.sub(x, mean, out=out).mul_(factor[i]).add_(mean).clamp_(0.0, 1.0)

    return map_checked(image, step)

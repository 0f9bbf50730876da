"""The blur corruptions on the OpenCV plane engine (:mod:`.planes`): Gaussian below 8 px, motion, defocus.

Each takes the kernel the public op built (:mod:`fcndepth.augment.blur`) and returns the same correlation,
clipped to [0, 1], the input's range checked in the engine's pass. The predicate is :func:`.planes.eligible`,
and for the Gaussian blur :func:`gaussian_blur_eligible`.
"""

from __future__ import annotations

import torch

from fcndepth.augment._cpu import planes

#: Radii below which the Gaussian blur of an eligible batch is exact on OpenCV's separable filter. Its cost grows
#: with the radius, where the reduced-resolution path's does not (docs/performance.md).
OPENCV_EXACT_BELOW_PX = 8.0


def gaussian_blur_eligible(image: torch.Tensor, sigma: float) -> bool:
    """Return whether OpenCV's separable filter blurs ``image``: sigma below 8 px and a :func:`.planes.eligible`
    batch."""
    return sigma < OPENCV_EXACT_BELOW_PX and planes.eligible(image)


def gaussian_blur(image: torch.Tensor, kernel: torch.Tensor, border_type: str) -> torch.Tensor:
    """Return ``image`` correlated with the 1-D Gaussian ``kernel`` along H and W (exact), clipped to [0, 1].

    Raises:
        ShapeError: for values outside [0, 1], checked plane by plane in the same pass.
    """
    return planes.separable_planes(image, kernel, kernel, border_type, clamp_unit=True, check_name="image")


def motion_blur(image: torch.Tensor, kernel: torch.Tensor, border_type: str) -> torch.Tensor:
    """Return ``image`` correlated with the 2-D motion ``kernel`` on OpenCV's direct filter, clipped to [0, 1].

    Raises:
        ShapeError: for values outside [0, 1], checked plane by plane in the same pass.
    """
    return planes.correlate_planes(image, kernel, border_type, clamp_unit=True, check_name="image")


def defocus_blur(image: torch.Tensor, kernel: torch.Tensor, radius_px: float, smooth: torch.Tensor,
                 border_type: str) -> torch.Tensor:
    """Return ``image`` correlated with the smoothed disk ``kernel``, in [0, 1].

    Kernels up to :data:`.planes.TILE` on a side go through OpenCV's direct filter; larger ones as the disk's
    rows on running sums, then the separable ``smooth`` (:func:`.planes.disk_blur_planes`).

    Args:
        image: (B, 3, H, W) float32/float64 CPU batch.
        kernel: the normalised disk of ``radius_px`` smoothed by ``smooth`` (``disk_kernel``).
        radius_px: the disk's radius in pixels.
        smooth: the odd 1-D Gaussian that smooths the disk's edge (``[1]`` for none).
        border_type: ``replicate`` or ``reflect``.

    Raises:
        ShapeError: for values outside [0, 1], checked plane by plane in the same pass.
    """
    if max(kernel.shape) <= planes.TILE:
        return planes.correlate_planes(image, kernel, border_type, clamp_unit=True, check_name="image")
    return planes.disk_blur_planes(image, float(radius_px), smooth, border_type, check_name="image")

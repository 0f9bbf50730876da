"""Pair corruptions for weather, sensor noise and digital artefacts (the classes ``conf/corruption/*.yaml`` name).

Shared per pair: the haze depth (frame t's), the fog field. Drawn per frame: noise, rain streak positions.
"""

from __future__ import annotations

from typing import Any

import torch

from fcndepth.augment.digital import jpeg, pixelate
from fcndepth.augment.noise import gaussian_noise, low_light, shot_noise
from fcndepth.augment.pair import PairCorruption
from fcndepth.augment.params import check_range
from fcndepth.augment.weather import apply_haze, fog, plasma_field, rain, snow, transmission


class PairHaze(PairCorruption):
    """Haze ``J t + A (1 - t)``, ``t = exp(-beta d)`` from frame t's dense depth (used for both frames).

    The transmission is computed (and the depth checked) once per pair: the first frame's call keeps it in the
    pair's ``params``, which both frames share and which live for one call.
    """

    needs_depth = True

    def __init__(self, beta_per_m: float, airlight: float = 0.8, min_valid_fraction: float = 0.95) -> None:
        super().__init__()
        self.beta_per_m = check_range(beta_per_m, "beta_per_m", 0.0)
        self.airlight = check_range(airlight, "airlight", 0.0, 1.0)
        self.min_valid_fraction = check_range(min_valid_fraction, "min_valid_fraction", 0.0, 1.0)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        if "transmission" not in params:
            params["transmission"] = transmission(depth, self.beta_per_m, images, self.min_valid_fraction)
        return apply_haze(images, params["transmission"], self.airlight)


class PairFog(PairCorruption):
    """ImageNet-C fog of ``strength`` with one plasma field (``roughness``) per pair, shared by both frames."""

    def __init__(self, strength: float, roughness: float = 0.5) -> None:
        super().__init__()
        self.strength = check_range(strength, "strength", 0.0)
        self.roughness = check_range(roughness, "roughness", 0.0, 1.0)

    def sample(self, batch: int, like: torch.Tensor, generator: torch.Generator | None) -> dict[str, Any]:
        h, w = like.shape[-2:]
        return {"field": plasma_field(batch, h, w, self.roughness, like, generator)}

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return fog(images, params["field"], self.strength)


class PairGaussianNoise(PairCorruption):
    """Gaussian noise of standard deviation ``sigma``, independent per frame."""

    def __init__(self, sigma: float) -> None:
        super().__init__()
        self.sigma = check_range(sigma, "sigma", 0.0, 1.0)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return gaussian_noise(images, self.sigma, generator)


class PairShotNoise(PairCorruption):
    """Poisson shot noise with ``photons`` at intensity 1, independent per frame."""

    def __init__(self, photons: float) -> None:
        super().__init__()
        self.photons = check_range(photons, "photons", 0.0, low_open=True)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return shot_noise(images, self.photons, generator)


class PairLowLight(PairCorruption):
    """Darkening ``gain * in ** gamma`` plus Poisson-Gaussian noise, noise independent per frame."""

    def __init__(self, gain: float, gamma: float, photons: float, read_noise: float) -> None:
        super().__init__()
        self.gain = check_range(gain, "gain", 0.0, 1.0)
        self.gamma = check_range(gamma, "gamma", 0.0, low_open=True)
        self.photons = check_range(photons, "photons", 0.0, low_open=True)
        self.read_noise = check_range(read_noise, "read_noise", 0.0, 1.0)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return low_light(images, self.gain, self.gamma, self.photons, self.read_noise, generator)


class PairJpeg(PairCorruption):
    """JPEG compression at ``quality`` (kornia's differentiable codec)."""

    def __init__(self, quality: float) -> None:
        super().__init__()
        self.quality = check_range(quality, "quality", 1.0, 100.0)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return jpeg(images, self.quality)


class PairPixelate(PairCorruption):
    """Pixelation: shrink by ``factor`` (area) and enlarge back (nearest), ImageNet-C."""

    def __init__(self, factor: float) -> None:
        super().__init__()
        self.factor = check_range(factor, "factor", 0.0, 1.0, low_open=True)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return pixelate(images, self.factor)


class PairRain(PairCorruption):
    """Rain streaks (kornia ``RandomRain``) of fixed size; positions drawn independently per frame (rain falls)."""

    def __init__(self, number_of_drops: int, drop_height_px: int, drop_width_px: int = 1) -> None:
        super().__init__()
        self.number_of_drops = int(check_range(number_of_drops, "number_of_drops", 0.0))
        self.drop_height_px = int(check_range(drop_height_px, "drop_height_px", 1.0))
        self.drop_width_px = int(drop_width_px)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return rain(images, self.number_of_drops, self.drop_height_px, self.drop_width_px, generator)


class PairSnow(PairCorruption):
    """kornia's snow (lightness below ``snow_coefficient`` scaled by ``brightness``) on both frames."""

    def __init__(self, snow_coefficient: float, brightness: float) -> None:
        super().__init__()
        self.snow_coefficient = check_range(snow_coefficient, "snow_coefficient", 0.0, 1.0)
        self.brightness = check_range(brightness, "brightness", 1.0)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return snow(images, self.snow_coefficient, self.brightness)

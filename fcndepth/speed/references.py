"""Per-image CPU reference implementations (Pillow, numpy, OpenCV, scikit-image) for the speed benchmark.

Each reference takes one (H, W, 3) uint8 frame and returns the corrupted uint8 frame, as a per-image pipeline in
the style of ImageNet-C would. They time the same operation as the batched ops of ``fcndepth.augment``
(``task=bench_corruptions``, ``task=bench_sweep``); the ops never use them, and they live with the other
developer tools in ``fcndepth.speed``. A :class:`~fcndepth.augment.pair.PairFunction` corruption names its own
(``reference:`` in its yaml), or has none.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import cv2
import numpy as np
import torch
from PIL import Image, ImageFilter

from fcndepth.augment import corruptions
from fcndepth.augment import corruptions_scene as scene
from fcndepth.augment.pair import PairCorruption, PairFunction
from fcndepth.errors import ConfigError

PerImage = Callable[[np.ndarray], np.ndarray]


def _u8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)


def _f(im: np.ndarray) -> np.ndarray:
    return im.astype(np.float32) / 255.0


def _pillow_blur(radius: float) -> PerImage:
    return lambda im: np.asarray(Image.fromarray(im).filter(ImageFilter.GaussianBlur(radius)))


def _cv2_filter(kernel: np.ndarray) -> PerImage:
    k = kernel.astype(np.float32)
    return lambda im: cv2.filter2D(im, -1, k, borderType=cv2.BORDER_REPLICATE)


def _jpeg(quality: int) -> PerImage:
    def run(im: np.ndarray) -> np.ndarray:
        buf = io.BytesIO()
        Image.fromarray(im).save(buf, "JPEG", quality=int(quality))
        return np.asarray(Image.open(buf).convert("RGB"))

    return run


def _pixelate(factor: float) -> PerImage:
    def run(im: np.ndarray) -> np.ndarray:
        h, w = im.shape[:2]
        small = Image.fromarray(im).resize((int(w * factor), int(h * factor)), Image.BOX)
        return np.asarray(small.resize((w, h), Image.BOX))

    return run


def _brightness(delta: float) -> PerImage:
    from skimage.color import hsv2rgb, rgb2hsv

    def run(im: np.ndarray) -> np.ndarray:
        hsv = rgb2hsv(_f(im))
        hsv[..., 2] = np.clip(hsv[..., 2] + delta, 0, 1)
        return _u8(hsv2rgb(hsv))

    return run


def _snow(coefficient: float, brightness: float) -> PerImage:
    def run(im: np.ndarray) -> np.ndarray:
        hls = cv2.cvtColor(_f(im), cv2.COLOR_RGB2HLS)
        light = hls[..., 1]
        dark = light < coefficient
        light[dark] = np.clip(light[dark] * brightness, 0, 1)
        return _u8(cv2.cvtColor(hls, cv2.COLOR_HLS2RGB))

    return run


def _rain(n: int, height: int, width: int, rng: np.random.Generator) -> PerImage:
    def run(im: np.ndarray) -> np.ndarray:
        out = im.copy()
        h, w = im.shape[:2]
        xs = rng.integers(max(0, -width), w - max(0, width), n)
        ys = rng.integers(0, h - height, n)
        for x, y in zip(xs.tolist(), ys.tolist()):
            cv2.line(out, (x, y), (x + width, y + height), (200, 200, 200), 1)
        return out

    return run


def plasma_numpy(height: int, width: int, roughness: float, rng: np.random.Generator) -> np.ndarray:
    """Return an (height, width) float32 diamond-square plasma fractal in [0, 1], in numpy (as ImageNet-C's fog).

    The grid is the smallest ``2^k + 1`` square that holds the field; each octave sets square centres to the mean
    of their four corners and edge midpoints to the mean of their (up to four) neighbours, plus uniform noise
    whose amplitude shrinks by ``roughness`` per octave; the crop is normalised to [0, 1].
    """
    n = 1 << max(1, math.ceil(math.log2(max(height, width, 2) - 1)))
    grid = np.zeros((n + 1, n + 1))
    grid[::n, ::n] = rng.uniform(-1.0, 1.0, (2, 2))
    step, amp = n, 1.0
    while step > 1:
        half = step // 2
        corners = grid[::step, ::step]
        centres = (corners[:-1, :-1] + corners[1:, :-1] + corners[:-1, 1:] + corners[1:, 1:]) / 4
        centres += amp * rng.uniform(-1.0, 1.0, centres.shape)
        grid[half::step, half::step] = centres
        # midpoints of vertical edges (rows half::step, columns ::step): two corners, up to two centres
        total = corners[:-1, :] + corners[1:, :]
        count = np.full(total.shape, 2.0)
        total[:, :-1] += centres
        total[:, 1:] += centres
        count[:, :-1] += 1
        count[:, 1:] += 1
        grid[half::step, ::step] = total / count + amp * rng.uniform(-1.0, 1.0, total.shape)
        # midpoints of horizontal edges (rows ::step, columns half::step)
        total = corners[:, :-1] + corners[:, 1:]
        count = np.full(total.shape, 2.0)
        total[:-1, :] += centres
        total[1:, :] += centres
        count[:-1, :] += 1
        count[1:, :] += 1
        grid[::step, half::step] = total / count + amp * rng.uniform(-1.0, 1.0, total.shape)
        step, amp = half, amp * roughness
    field = grid[:height, :width]
    field = field - field.min()
    return (field / max(float(field.max()), 1e-12)).astype(np.float32)


class Scene(NamedTuple):
    """What a reference may need beyond the corruption: the frames' depth and fog field, the noise generator."""

    depth_m: np.ndarray  # (H, W) dense depth in metres, for haze
    field: np.ndarray  # (H, W) fog field in [0, 1]
    rng: np.random.Generator  # for noise and rain
    seed: int  # the seed ours draws its parameters from (the motion-blur angle)


# A reference builder: (corruption, scene) -> (description, per-image function).
Builder = Callable[[Any, Scene], tuple[str, PerImage]]


def _gaussian_blur(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "Pillow GaussianBlur", _pillow_blur(c.radius_px)


def _motion_blur(c: Any, scene: Scene) -> tuple[str, PerImage]:
    from fcndepth.augment.blur import motion_kernel

    # The angle ours draws first from the same seed: a line at a general angle has about twice the non-zero
    # taps of the horizontal one, and OpenCV's direct filter visits only those.
    angle = c.sample(1, torch.empty(0), torch.Generator().manual_seed(scene.seed))["angle_deg"]
    k = motion_kernel(c.length_px, angle, torch.float64, torch.device("cpu")).numpy()
    return "OpenCV filter2D", _cv2_filter(k)


def _defocus_blur(c: Any, scene: Scene) -> tuple[str, PerImage]:
    from fcndepth.augment.blur import disk_kernel

    k = disk_kernel(c.radius_px, c.alias_sigma_px, torch.float64, torch.device("cpu")).numpy()
    return "OpenCV filter2D (as ImageNet-C)", _cv2_filter(k)


def _darken(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "numpy", lambda im: _u8(c.gain * _f(im) ** c.gamma)


def _gamma(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "numpy", lambda im: _u8(_f(im) ** c.gamma)


def _contrast(c: Any, scene: Scene) -> tuple[str, PerImage]:
    def contrast(im: np.ndarray) -> np.ndarray:
        x = _f(im)
        m = x.mean(axis=(0, 1), keepdims=True)
        return _u8((x - m) * c.factor + m)

    return "numpy", contrast


def _brightness_ref(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "scikit-image HSV (as ImageNet-C)", _brightness(c.delta)


def _haze(c: Any, scene: Scene) -> tuple[str, PerImage]:
    t = np.exp(-c.beta_per_m * scene.depth_m)[..., None].astype(np.float32)
    return "numpy", lambda im: _u8(_f(im) * t + c.airlight * (1 - t))


def _fog(c: Any, scene: Scene) -> tuple[str, PerImage]:
    from fcndepth.augment.weather import FIELD_REDUCTION

    def fog(im: np.ndarray) -> np.ndarray:
        # A fresh field per image, grown at the reduced size ours uses and enlarged bilinearly.
        h, w = im.shape[:2]
        small = plasma_numpy(-(-h // FIELD_REDUCTION), -(-w // FIELD_REDUCTION), c.roughness, scene.rng)
        f = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)[..., None]
        x = _f(im)
        peak = x.max()
        return _u8((x + c.strength * f) * peak / (peak + c.strength))

    return "numpy diamond-square field per image, as ImageNet-C", fog


def _gaussian_noise(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "numpy", lambda im: _u8(_f(im) + scene.rng.normal(size=im.shape, scale=c.sigma).astype(np.float32))


def _shot_noise(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "numpy", lambda im: _u8(scene.rng.poisson(_f(im) * c.photons) / c.photons)


def _low_light(c: Any, scene: Scene) -> tuple[str, PerImage]:
    def low_light(im: np.ndarray) -> np.ndarray:
        dark = c.gain * _f(im) ** c.gamma
        shot = scene.rng.poisson(dark * c.photons) / c.photons
        return _u8(shot + scene.rng.normal(size=im.shape, scale=c.read_noise))

    return "numpy", low_light


def _jpeg_ref(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "Pillow JPEG", _jpeg(round(c.quality))


def _pixelate_ref(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "Pillow BOX resize (as ImageNet-C)", _pixelate(c.factor)


def _rain_ref(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "OpenCV line", _rain(c.number_of_drops, c.drop_height_px, c.drop_width_px, scene.rng)


def _snow_ref(c: Any, scene: Scene) -> tuple[str, PerImage]:
    return "OpenCV HLS", _snow(c.snow_coefficient, c.brightness)


# One reference per corruption class (the registry's classes; a subclass needs its own entry).
REFERENCES: dict[type, Builder] = {
    corruptions.PairGaussianBlur: _gaussian_blur,
    corruptions.PairMotionBlur: _motion_blur,
    corruptions.PairDefocusBlur: _defocus_blur,
    corruptions.PairDarken: _darken,
    corruptions.PairGamma: _gamma,
    corruptions.PairContrast: _contrast,
    corruptions.PairBrightness: _brightness_ref,
    scene.PairHaze: _haze,
    scene.PairFog: _fog,
    scene.PairGaussianNoise: _gaussian_noise,
    scene.PairShotNoise: _shot_noise,
    scene.PairLowLight: _low_light,
    scene.PairJpeg: _jpeg_ref,
    scene.PairPixelate: _pixelate_ref,
    scene.PairRain: _rain_ref,
    scene.PairSnow: _snow_ref,
}


# The references that read nothing but the frame (no depth, fog field or noise draw): what a per-image workflow
# over a dataset's frames (task=bench_sweep's KITTI-C side) can apply.
FRAME_ONLY: frozenset[type] = frozenset({corruptions.PairGaussianBlur, corruptions.PairDarken, corruptions.PairGamma,
                                         corruptions.PairContrast})


def has_reference(corruption: PairCorruption) -> bool:
    """Return whether :func:`reference_for` has a per-image reference for ``corruption``."""
    if isinstance(corruption, PairFunction):
        return corruption.reference is not None
    return type(corruption) in REFERENCES


def frame_only(corruption: PairCorruption) -> bool:
    """Return whether the reference of ``corruption`` reads the frame alone (:data:`FRAME_ONLY`, or a function's)."""
    return isinstance(corruption, PairFunction) or type(corruption) in FRAME_ONLY


def _function_reference(corruption: PairFunction) -> tuple[str, PerImage]:
    ref, params = corruption.reference, corruption.params
    if ref is None:
        raise ConfigError(f"no per-image reference for the corruption function {corruption.fn_name} (its yaml "
                          "names none: add reference: module.function)")
    return getattr(ref, "__name__", type(ref).__name__), lambda im: ref(im, **params)


def reference_for(
    corruption: PairCorruption, depth_m: np.ndarray | None = None, field: np.ndarray | None = None, seed: int = 0
) -> tuple[str, PerImage]:
    """Return ``(description, per-image function)`` of the CPU reference for ``corruption`` (:data:`REFERENCES`).

    Args:
        corruption: a pair corruption from the registry.
        depth_m: (H, W) dense depth in metres for haze; may be None where :func:`frame_only`.
        field: (H, W) fog field in [0, 1] (the reference does not time the fractal's generation); may be None
            where :func:`frame_only`.
        seed: seed of the numpy generator for noise and rain, and of the motion-blur angle.

    Raises:
        ConfigError: naming the corruption's class (or function) when it has no reference (see
            :func:`has_reference`), or when its reference needs the depth and fog field and they are not given.
    """
    kind = type(corruption)
    if isinstance(corruption, PairFunction):
        return _function_reference(corruption)
    build = REFERENCES.get(kind)
    if build is None:
        known = ", ".join(sorted(k.__name__ for k in REFERENCES))
        raise ConfigError(f"no per-image reference for {kind.__name__} (references exist for {known})")
    if not frame_only(corruption) and (depth_m is None or field is None):
        only = ", ".join(sorted(k.__name__ for k in FRAME_ONLY | {PairFunction}))
        raise ConfigError(f"the per-image reference for {kind.__name__} needs the frame's depth and fog field "
                          f"(frame-only references: {only})")
    return build(corruption, Scene(depth_m, field, np.random.default_rng(seed), seed))

"""Layers shared by the FCN zoo: the encoder (strided 3×3 convolution blocks), transposed-convolution
upsamplers, the log-depth output head, and the input check every model runs.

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
from collections.abc import Sequence

import torch
from torch import nn

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError

ENCODER_STRIDES = (2, 2, 2, 1, 2)
# With norm="ibn", the first this-many encoder stages normalise half their channels per image (IBN-Net puts
# instance normalisation in the shallow layers, where appearance lives, and keeps the deep ones batch-normalised).
IBN_STAGES = 3


def positive_ints(values: Sequence[int], length: int, field: str) -> tuple[int, ...]:
    """Return ``values`` as a tuple of ``length`` positive ints (YAML lists arrive as ListConfig).

    Raises:
        ConfigError: on another length, a non-integer or a value <= 0 (the message names ``field``).
    """
    try:
        out = tuple(int(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{field}: expected {length} positive integers, got {values!r}") from exc
    if len(out) != length or min(out) <= 0:
        raise ConfigError(f"{field}: expected {length} positive integers, got {list(out)}")
    return out


NORMS = ("none", "batch", "instance", "ibn")


def check_norm(norm: str) -> str:
    """Return ``norm`` after checking it is one of :data:`NORMS`.

    Raises:
        ConfigError: on another value (the message names ``model.norm``).
    """
    if str(norm) not in NORMS:
        raise ConfigError(f"model.norm: expected one of {', '.join(NORMS)}, got {norm!r}")
    return str(norm)


class HalfInstanceNorm(nn.Module):
    """Normalise the first half of the channels per image (instance norm), the rest over the batch (IBN-Net's IBN-a).

    Instance normalisation removes each image's own feature contrast and brightness, the part of appearance that
    differs between rendered and real frames; batch normalisation keeps what the other half of the channels
    carries across images (Pan et al., "Two at Once", ECCV 2018). Both halves are affine.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.split = int(channels) // 2
        self.inorm = nn.InstanceNorm2d(self.split, affine=True)
        self.bnorm = nn.BatchNorm2d(int(channels) - self.split)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return ``x`` (B, C, H, W) normalised, the same shape."""
        a, b = torch.split(x, [self.split, x.shape[1] - self.split], dim=1)
        return torch.cat([self.inorm(a.contiguous()), self.bnorm(b.contiguous())], dim=1)


def norm_layer(norm: str, channels: int, instance: bool) -> list[nn.Module]:
    """Return the normalisation layer for ``channels`` after a convolution (an empty list for ``"none"``).

    ``"batch"``: BatchNorm2d. ``"instance"``: InstanceNorm2d (affine, per image). ``"ibn"``:
    :class:`HalfInstanceNorm` where ``instance`` is true (the shallow stages), else BatchNorm2d.
    """
    norm = check_norm(norm)
    if norm == "none":
        return []
    if norm == "instance":
        return [nn.InstanceNorm2d(channels, affine=True)]
    if norm == "ibn" and instance:
        return [HalfInstanceNorm(channels)]
    return [nn.BatchNorm2d(channels)]


STYLE_AUGS = ("none", "mixstyle", "dsu")


def check_style_aug(mode: str, p: float) -> tuple[str, float]:
    """Return ``(mode, p)`` after checking that ``mode`` is one of :data:`STYLE_AUGS` and ``0 <= p <= 1``.

    Raises:
        ConfigError: naming ``model.style_aug`` or ``model.style_aug_p``.
    """
    if str(mode) not in STYLE_AUGS:
        raise ConfigError(f"model.style_aug: expected one of {', '.join(STYLE_AUGS)}, got {mode!r}")
    p = float(p)
    if not 0.0 <= p <= 1.0:
        raise ConfigError(f"model.style_aug_p: expected a probability in [0, 1], got {p}")
    return str(mode), p


def feature_style(x: torch.Tensor, eps: float = 1e-6) -> tuple[torch.Tensor, torch.Tensor]:
    """Return the per-image, per-channel mean and standard deviation of ``x`` (B, C, H, W), each (B, C, 1, 1)."""
    mu = x.mean(dim=(2, 3), keepdim=True)
    sig = (x.var(dim=(2, 3), keepdim=True, unbiased=False) + eps).sqrt()
    return mu, sig


def mix_style(x: torch.Tensor, lam: torch.Tensor, perm: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Return ``x`` with each image's feature style mixed with another image's (MixStyle).

    Image ``b`` keeps its normalised content and takes the mean ``lam_b mu_b + (1 - lam_b) mu_perm[b]`` and the
    standard deviation ``lam_b sig_b + (1 - lam_b) sig_perm[b]`` per channel (Zhou et al., "Domain
    Generalization with MixStyle", ICLR 2021). The statistics are constants for the gradient, as there.

    Args:
        x: (B, C, H, W) features.
        lam: (B,) mixing weights in [0, 1] (1 keeps the image's own style).
        perm: (B,) the index of the image whose style is mixed in.
    """
    mu, sig = feature_style(x, eps)
    mu, sig = mu.detach(), sig.detach()
    w = lam.to(x.dtype).view(-1, 1, 1, 1)
    mu_mix = w * mu + (1 - w) * mu[perm]
    sig_mix = w * sig + (1 - w) * sig[perm]
    return (x - mu) / sig * sig_mix + mu_mix


def style_noise(x: torch.Tensor, z_mu: torch.Tensor, z_sig: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Return ``x`` with its feature statistics moved by the batch's own spread of them (DSU).

    Each image's per-channel mean becomes ``mu + z_mu · std_b(mu)`` and its standard deviation
    ``sig + z_sig · std_b(sig)``, where ``std_b`` is the spread of the statistic over the batch, per channel
    (Li et al., "Uncertainty Modeling for Out-of-Distribution Generalization", ICLR 2022): styles that no
    rendered image has, in the directions in which rendered images already differ.

    Args:
        x: (B, C, H, W) features, B >= 2.
        z_mu, z_sig: (B, C, 1, 1) standard-normal draws.
    """
    mu, sig = feature_style(x, eps)
    spread_mu = (mu.var(dim=0, keepdim=True, unbiased=False) + eps).sqrt()
    spread_sig = (sig.var(dim=0, keepdim=True, unbiased=False) + eps).sqrt()
    return (x - mu) / sig * (sig + z_sig.to(x.dtype) * spread_sig) + (mu + z_mu.to(x.dtype) * spread_mu)


class StyleAugment(nn.Module):
    """Perturb the feature statistics of a batch while training, a style augmentation inside the network.

    With probability ``p`` per call (the whole batch together), ``"mixstyle"`` mixes each image's per-channel
    feature mean and standard deviation with another image's (:func:`mix_style`, weights drawn from
    Beta(0.1, 0.1), a random partner) and ``"dsu"`` moves them by Gaussian noise scaled by the batch's spread
    (:func:`style_noise`). Evaluation (``eval()``), ``"none"`` and batches of one image return the input
    itself. It has no parameters or buffers: the state-dict keys of a network do not depend on it.

    Args:
        mode: ``"none"``, ``"mixstyle"`` or ``"dsu"``.
        p: the probability that a training call perturbs its batch.
    """

    def __init__(self, mode: str = "none", p: float = 0.5) -> None:
        super().__init__()
        self.mode, self.p = check_style_aug(mode, p)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return ``x`` (B, C, H, W), restyled while training (see the class), else unchanged."""
        if not self.training or self.mode == "none" or x.shape[0] < 2:
            return x
        if float(torch.rand(1)) >= self.p:
            return x
        b = x.shape[0]
        if self.mode == "mixstyle":
            alpha = torch.full((b,), 0.1, device=x.device)
            g1, g2 = torch._standard_gamma(alpha), torch._standard_gamma(alpha)
            return mix_style(x, g1 / (g1 + g2).clamp_min(1e-12), torch.randperm(b, device=x.device))
        c = x.shape[1]
        return style_noise(x, torch.randn(b, c, 1, 1, device=x.device), torch.randn(b, c, 1, 1, device=x.device))

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(model)``."""
        return f"mode={self.mode!r}, p={self.p}"


def conv3x3_relu(
    in_channels: int, out_channels: int, stride: int = 1, separable: bool = False, norm: str = "none",
    instance: bool = False,
) -> nn.Sequential:
    """Return a 3×3 convolution (padding 1, the given stride), an optional normalisation, then ReLU.

    With ``separable`` the convolution is depthwise 3×3 → ReLU → pointwise 1×1 (MobileNet style), so the
    weights sit at indices 0 and 2 of the returned ``nn.Sequential``. ``norm`` and ``instance`` pick the
    normalisation after the (last) convolution (:func:`norm_layer`); with ``"none"`` there is none, as in the
    paper, and the state-dict keys are those of every checkpoint before the option existed.
    """
    if separable:
        layers: list[nn.Module] = [
            nn.Conv2d(in_channels, in_channels, 3, stride=stride, padding=1, groups=in_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(in_channels, out_channels, 1),
        ]
    else:
        layers = [nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1)]
    return nn.Sequential(*layers, *norm_layer(norm, out_channels, instance), nn.ReLU(inplace=True))


class Encoder(nn.Module):
    """Return the five feature maps of the paper's encoder: strided 3×3 convolutions with ReLU, no pooling.

    Stage ``enc{i}`` is :func:`conv3x3_relu` with stride ``strides[i - 1]``; with ``separable`` every stage
    after the first is depthwise-separable. ``num_ch_enc`` lists the channels of the five features, the
    contract with a decoder (monodepth2's); ``downsample`` is the product of the strides, which H and W must
    be multiples of.

    Models subclass it rather than hold one (:class:`~fcndepth.models.fcn.DepthFCN`,
    :class:`~fcndepth.models.fast.FastDepthFCN`): the stages are then the model's own attributes, and their
    weights keep the state-dict keys ``enc1.0.weight`` … ``enc5.0.bias`` that every checkpoint has, with no key
    mapping. A subclass adds its decoder and its own ``forward`` (depth), reading the features with
    :meth:`features` (docs/interfaces.md, "A new architecture").

    Args:
        in_channels: channels of the input.
        widths: output channels of the five stages.
        strides: stride of each stage.
        separable: depthwise 3×3 + pointwise 1×1 convolutions in the stages after the first.
        norm: normalisation after each stage's convolution: ``"none"`` (the paper's), ``"batch"``,
            ``"instance"`` or ``"ibn"`` (half instance, half batch in the first :data:`IBN_STAGES` stages, batch
            after them; :func:`norm_layer`).
        style_aug: ``"none"``, ``"mixstyle"`` or ``"dsu"``: perturb the feature statistics after each of the
            first :data:`IBN_STAGES` stages while training (:class:`StyleAugment`); no weights, no effect in
            evaluation.
        style_aug_p: the probability that each of those stages perturbs a training batch.

    Raises:
        ConfigError: on width or stride lists that are not five positive integers.

    Shape:
        - Input: (B, in_channels, H, W), H and W multiples of ``downsample``.
        - Output: five tensors (B, num_ch_enc[i], H / s_i, W / s_i), s_i the product of the first i + 1 strides.

    Example:
        >>> enc = Encoder(5, (8, 8, 16, 16, 32))
        >>> enc.num_ch_enc, enc.downsample
        ((8, 8, 16, 16, 32), 16)
        >>> [tuple(f.shape[1:]) for f in enc(torch.rand(1, 5, 32, 64))]
        [(8, 16, 32), (8, 8, 16), (16, 4, 8), (16, 4, 8), (32, 2, 4)]
    """

    def __init__(
        self,
        in_channels: int,
        widths: Sequence[int],
        strides: Sequence[int] = ENCODER_STRIDES,
        separable: bool = False,
        norm: str = "none",
        style_aug: str = "none",
        style_aug_p: float = 0.5,
    ) -> None:
        super().__init__()
        self.norm = check_norm(norm)
        self.style = StyleAugment(style_aug, style_aug_p)
        self.num_ch_enc = positive_ints(widths, 5, "model.widths")
        self.strides = positive_ints(strides, 5, "encoder strides")
        self.downsample = math.prod(self.strides)
        chans = (int(in_channels), *self.num_ch_enc)
        self.enc1, self.enc2, self.enc3, self.enc4, self.enc5 = (
            conv3x3_relu(chans[i], chans[i + 1], self.strides[i], separable=bool(separable) and i > 0,
                         norm=self.norm, instance=i < IBN_STAGES)
            for i in range(5)
        )

    def features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Return the five stage outputs for ``x``, finest first (unchecked: the calling ``forward`` checks ``x``)."""
        f1 = self.style(self.enc1(x))
        f2 = self.style(self.enc2(f1))
        f3 = self.style(self.enc3(f2))
        f4 = self.enc4(f3)
        return [f1, f2, f3, f4, self.enc5(f4)]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Return the five feature maps of ``x`` (see Shape).

        Raises:
            ShapeError: if ``x`` is not (B, in_channels, H, W) float with H and W multiples of ``downsample``.
        """
        if not torch.jit.is_scripting():
            self._check_input(x)
        return self.features(x)

    def _check_input(self, x: torch.Tensor) -> None:
        if checks_enabled():
            check_model_input(x, self.enc1[0].in_channels, self.downsample, type(self).__name__)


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

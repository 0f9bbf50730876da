"""Depth training losses, each masked by ``valid`` and by the configured depth range.

Every loss is a functional op plus a thin ``nn.Module`` (what ``instantiate(cfg.loss)`` returns), called as
``loss(pred, gt, valid) -> scalar``. A pixel counts when ``valid`` is True, the ground truth is finite and
``min_depth_m <= gt <= max_depth_m``. Pixels are pooled over the whole batch except for the
scale-invariant loss, which is defined per image (its scale term removes each image's own mean log error)
and then averaged over the images that have pixels. A batch with no counted pixel gives a zero loss that is
still attached to the graph, so a step (and a DistributedDataParallel all-reduce) goes ahead harmlessly.

- ``log_rmse``: sqrt(mean (ln p − ln g)²), the paper's training loss.
- ``rmse``: sqrt(mean (p − g)²) in metres.
- ``si_log``: Eigen et al. (NIPS 2014): mean d² − λ (mean d)², d = ln p − ln g, per image; λ = 0.5 is their
  training choice, λ = 1 the fully scale-invariant error, λ = 0 the log MSE.
- ``berhu``: the reverse Huber loss of Laina et al. (3DV 2016) on p − g in metres: |e| for |e| ≤ c,
  (e² + c²) / 2c above, with c = threshold_rel · max |e| over the batch's counted pixels (no gradient through c).
- ``log_rmse_grad``: ``log_rmse`` plus ``grad_weight`` times the multi-scale gradient-matching term of Li and
  Snavely (MegaDepth, CVPR 2018): with R = ln p − ln g, the mean of |R(x+1) − R(x)| and |R(y+1) − R(y)| over
  neighbour pairs whose two pixels are counted, at ``scales`` scales (every 2^k-th pixel, k = 0 …), averaged over
  the scales that have a pair. R's gradient is blind to each image's scale and sees only where depth edges lie
  and how sharp they are, which the log RMSE leaves to the mean.
"""

from __future__ import annotations

import torch
from torch import nn

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError
from fcndepth.models.layers import check_depth_range

# sqrt'(0) is infinite: a perfect prediction must not produce a NaN gradient.
_SQRT_FLOOR = 1e-12


def loss_mask(gt: torch.Tensor, valid: torch.Tensor, min_depth_m: float, max_depth_m: float) -> torch.Tensor:
    """Return the (B, 1, H, W) bool mask of pixels a loss counts: valid, finite, inside [min, max] metres."""
    return valid.bool() & torch.isfinite(gt) & (gt >= min_depth_m) & (gt <= max_depth_m)


def _check(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> None:
    check_shape(pred, ["B", 1, "H", "W"], "loss pred")
    check_shape(gt, list(pred.shape), "loss gt")
    check_shape(valid, list(pred.shape), "loss valid")
    if valid.dtype != torch.bool:
        raise ShapeError(f"loss valid: expected a bool mask, got dtype {valid.dtype}")


def _f(x: torch.Tensor) -> torch.Tensor:
    """Return ``x`` in float32 (bf16 autocast outputs), or as it is when already float64 (gradcheck)."""
    return x if x.dtype == torch.float64 else x.float()


def _empty(pred: torch.Tensor) -> torch.Tensor:
    return pred.sum() * 0.0


def log_rmse(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Return sqrt(mean over ``mask`` of (ln pred − ln gt)²), pooled over the batch (0 if the mask is empty)."""
    if not bool(mask.any()):
        return _empty(pred)
    d = torch.log(_f(pred)[mask]) - torch.log(_f(gt)[mask])
    return torch.sqrt((d * d).mean().clamp_min(_SQRT_FLOOR))


def rmse(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Return sqrt(mean over ``mask`` of (pred − gt)²) in metres, pooled over the batch (0 if empty)."""
    if not bool(mask.any()):
        return _empty(pred)
    e = _f(pred)[mask] - _f(gt)[mask]
    return torch.sqrt((e * e).mean().clamp_min(_SQRT_FLOOR))


def si_log(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor, lambda_: float = 0.5) -> torch.Tensor:
    """Return the mean over images of mean d² − λ (mean d)², d = ln pred − ln gt over each image's mask.

    Images without a counted pixel are left out; the result is 0 if no image has one.
    """
    b = pred.shape[0]
    m = mask.reshape(b, -1).float()
    n = m.sum(dim=1)
    has = n > 0
    if not bool(has.any()):
        return _empty(pred)
    # Masked pixels get log ratio 0 (pred := gt := 1 there), so they add nothing to the sums.
    safe_pred = torch.where(mask, _f(pred), torch.ones_like(_f(pred)))
    safe_gt = torch.where(mask, _f(gt), torch.ones_like(_f(gt)))
    d = (torch.log(safe_pred) - torch.log(safe_gt)).reshape(b, -1)
    n_safe = n.clamp_min(1.0)
    mean_d = d.sum(dim=1) / n_safe
    mean_d2 = (d * d).sum(dim=1) / n_safe
    per_image = mean_d2 - lambda_ * mean_d * mean_d
    return per_image[has].mean()


def berhu(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor, threshold_rel: float = 0.2) -> torch.Tensor:
    """Return the mean reverse Huber loss of pred − gt (metres) over ``mask``, c = threshold_rel · max |e|."""
    if not bool(mask.any()):
        return _empty(pred)
    e = (_f(pred)[mask] - _f(gt)[mask]).abs()
    c = (threshold_rel * e.detach().max()).clamp_min(1e-6)
    return torch.where(e <= c, e, (e * e + c * c) / (2 * c)).mean()


def gradient_matching(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor, scales: int = 4) -> torch.Tensor:
    """Return the multi-scale gradient-matching term of R = ln pred − ln gt over ``mask`` (module docstring).

    At scale k the maps are taken at every 2^k-th pixel; each scale's term is the mean absolute difference of R
    over horizontal and vertical neighbour pairs with both pixels in ``mask``, pooled over the batch. The result
    is the mean over the scales that have a pair (0, still attached to the graph, when none has).
    """
    safe_pred = torch.where(mask, _f(pred), torch.ones_like(_f(pred)))
    safe_gt = torch.where(mask, _f(gt), torch.ones_like(_f(gt)))
    r = torch.log(safe_pred) - torch.log(safe_gt)
    terms = []
    for k in range(scales):
        step = 2**k
        rk, mk = r[..., ::step, ::step], mask[..., ::step, ::step]
        pair_x = mk[..., :, 1:] & mk[..., :, :-1]
        pair_y = mk[..., 1:, :] & mk[..., :-1, :]
        n = pair_x.sum() + pair_y.sum()
        if int(n) == 0:
            continue
        dx = (rk[..., :, 1:] - rk[..., :, :-1]).abs()[pair_x].sum()
        dy = (rk[..., 1:, :] - rk[..., :-1, :]).abs()[pair_y].sum()
        terms.append((dx + dy) / n)
    if not terms:
        return _empty(pred)
    return torch.stack(terms).mean()


class DepthLoss(nn.Module):
    """Base of the loss modules: holds the depth range and builds the mask.

    Args:
        min_depth_m: ground truth nearer than this is ignored.
        max_depth_m: ground truth farther than this is ignored.

    Shape:
        - pred, gt: (B, 1, H, W) metres; valid: (B, 1, H, W) bool.
        - Output: scalar float32 tensor.
    """

    name = "depth_loss"

    def __init__(self, min_depth_m: float = 0.5, max_depth_m: float = 200.0) -> None:
        super().__init__()
        self.min_depth_m, self.max_depth_m = check_depth_range(min_depth_m, max_depth_m, f"loss {self.name}")

    def forward(self, pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Return the scalar loss of ``pred`` against ``gt`` over the counted pixels.

        Raises:
            ShapeError: if the three tensors are not the same (B, 1, H, W) shape or ``valid`` is not bool.
        """
        _check(pred, gt, valid)
        return self._loss(pred, gt, loss_mask(gt, valid, self.min_depth_m, self.max_depth_m))

    def _loss(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(loss)``."""
        return f"depth_range_m=({self.min_depth_m}, {self.max_depth_m})"


class LogRMSELoss(DepthLoss):
    """The paper's training loss: root mean squared error of log depth (see :func:`log_rmse`)."""

    name = "log_rmse"

    def _loss(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return log_rmse(pred, gt, mask)


class RMSELoss(DepthLoss):
    """Root mean squared error of depth in metres (see :func:`rmse`)."""

    name = "rmse"

    def _loss(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return rmse(pred, gt, mask)


class ScaleInvariantLogLoss(DepthLoss):
    """Eigen et al.'s scale-invariant log loss with weight ``lambda_`` (see :func:`si_log`).

    Args:
        lambda_: weight of the squared-mean term, in [0, 1].
        min_depth_m: ground truth nearer than this is ignored.
        max_depth_m: ground truth farther than this is ignored.

    Raises:
        ConfigError: if ``lambda_`` is outside [0, 1] (above 1 the loss is unbounded below).
    """

    name = "si_log"

    def __init__(self, lambda_: float = 0.5, min_depth_m: float = 0.5, max_depth_m: float = 200.0) -> None:
        super().__init__(min_depth_m, max_depth_m)
        self.lambda_ = float(lambda_)
        if not 0.0 <= self.lambda_ <= 1.0:
            raise ConfigError(f"loss si_log.lambda_: expected a value in [0, 1], got {lambda_}")

    def _loss(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return si_log(pred, gt, mask, self.lambda_)

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(loss)``."""
        return f"lambda_={self.lambda_}, " + super().extra_repr()


class BerHuLoss(DepthLoss):
    """The reverse Huber loss of Laina et al. (see :func:`berhu`).

    Args:
        threshold_rel: c as a fraction of the batch's largest absolute error, in (0, 1].
        min_depth_m: ground truth nearer than this is ignored.
        max_depth_m: ground truth farther than this is ignored.

    Raises:
        ConfigError: if ``threshold_rel`` is outside (0, 1].
    """

    name = "berhu"

    def __init__(self, threshold_rel: float = 0.2, min_depth_m: float = 0.5, max_depth_m: float = 200.0) -> None:
        super().__init__(min_depth_m, max_depth_m)
        self.threshold_rel = float(threshold_rel)
        if not 0.0 < self.threshold_rel <= 1.0:
            raise ConfigError(f"loss berhu.threshold_rel: expected a value in (0, 1], got {threshold_rel}")

    def _loss(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return berhu(pred, gt, mask, self.threshold_rel)

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(loss)``."""
        return f"threshold_rel={self.threshold_rel}, " + super().extra_repr()


class LogRMSEGradLoss(DepthLoss):
    """The log RMSE plus a weighted multi-scale gradient-matching term (see :func:`gradient_matching`).

    Args:
        grad_weight: weight of the gradient term, >= 0 (0 is the log RMSE alone).
        scales: number of scales, >= 1 (every 2^k-th pixel, k = 0 … scales − 1).
        min_depth_m: ground truth nearer than this is ignored.
        max_depth_m: ground truth farther than this is ignored.

    Raises:
        ConfigError: if ``grad_weight`` is negative or ``scales`` is below 1.
    """

    name = "log_rmse_grad"

    def __init__(self, grad_weight: float = 0.5, scales: int = 4, min_depth_m: float = 0.5,
                 max_depth_m: float = 200.0) -> None:
        super().__init__(min_depth_m, max_depth_m)
        self.grad_weight = float(grad_weight)
        self.scales = int(scales)
        if not self.grad_weight >= 0.0:
            raise ConfigError(f"loss log_rmse_grad.grad_weight: expected a value >= 0, got {grad_weight}")
        if self.scales < 1 or self.scales != scales:
            raise ConfigError(f"loss log_rmse_grad.scales: expected an integer >= 1, got {scales}")

    def _loss(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return log_rmse(pred, gt, mask) + self.grad_weight * gradient_matching(pred, gt, mask, self.scales)

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(loss)``."""
        return f"grad_weight={self.grad_weight}, scales={self.scales}, " + super().extra_repr()

"""Random depth-evaluation cases shared by the metric tests (formulas, protocol, evaluator)."""

from __future__ import annotations

import numpy as np
import torch


def random_case(seed: int, b: int = 3, h: int = 24, w: int = 40, pred_hw: tuple[int, int] | None = None):
    """Return ``(pred, gt, valid)`` numpy arrays of shapes (B, h', w'), (B, H, W), (B, H, W)."""
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 120.0, size=(b, h, w))
    valid = rng.random((b, h, w)) > 0.25
    ph, pw = pred_hw or (h, w)
    pred = np.exp(rng.normal(np.log(30.0), 0.8, size=(b, ph, pw)))
    pred[:, 0, 0] = 1e-5  # below the minimum: exercises the clamp
    return pred, gt, valid


def as_torch(pred, gt, valid):
    """Return the case as float32 (B, 1, H, W) tensors and a bool mask, as a data loader gives them."""
    return (torch.from_numpy(pred).float()[:, None], torch.from_numpy(gt).float()[:, None],
            torch.from_numpy(valid)[:, None])

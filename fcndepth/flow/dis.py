"""``flow=dis``: OpenCV's Dense Inverse Search (Kroeger et al., ECCV 2016), the real-time backend.

DIS works on 8-bit grayscale, so frames are converted with BT.601 luma and rounded. ``calc(I0, I1)``
returns flow on I0's grid pointing to where each pixel lies in I1, so it is called as
``calc(gray_t, gray_prev)`` to give this package's convention (frame t's grid, into frame t-1).

Threads: OpenCV parallelises DIS over its own thread pool, which is a process-wide setting
(``cv2.setNumThreads``). ``num_threads`` sets it before each call (null leaves OpenCV's choice alone).
The default 1 keeps OpenCV's pool from competing with PyTorch's intra-op threads and with data-loader
workers on small CPUs; at 128×416 the ultrafast preset takes about a millisecond on one core, so more
threads buy little within one pair. The pairs of a batch are instead spread over ``pair_workers`` Python
threads, each with its own DIS instance (OpenCV releases the GIL while it computes, and PyTorch is idle
meanwhile); the default (null) uses as many as PyTorch has intra-op threads. Each pair's flow is the same
whatever the number of workers.
"""

from __future__ import annotations

import threading
from typing import Any

import cv2
import numpy as np
import torch

from fcndepth.errors import ConfigError
from fcndepth.flow.base import FlowBackend, to_gray_uint8
from fcndepth.speed.threads import thread_map

PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


class DISFlow(FlowBackend):
    """OpenCV DIS optical flow with one of its presets.

    Args:
        preset: ``ultrafast``, ``fast`` or ``medium`` (finer patches and more iterations, slower).
        num_threads: OpenCV threads to use while computing (``cv2.setNumThreads``); None leaves it unchanged.

    Raises:
        ConfigError: for an unknown preset or a thread count below 0.

    Example:
        >>> img = torch.rand(1, 3, 32, 48)
        >>> DISFlow("ultrafast")(img, img).shape
        torch.Size([1, 2, 32, 48])
    """

    name = "dis"

    def __init__(self, preset: str = "ultrafast", num_threads: int | None = 1, pair_workers: int | None = None
                 ) -> None:
        if preset not in PRESETS:
            raise ConfigError(f"flow.preset: expected one of {sorted(PRESETS)}, got {preset!r}")
        if num_threads is not None and int(num_threads) < 0:
            raise ConfigError(f"flow.num_threads: expected >= 0 or null, got {num_threads}")
        if pair_workers is not None and int(pair_workers) < 1:
            raise ConfigError(f"flow.pair_workers: expected >= 1 or null, got {pair_workers}")
        self.preset = preset
        self.num_threads = None if num_threads is None else int(num_threads)
        self.pair_workers = None if pair_workers is None else int(pair_workers)
        self._local = threading.local()

    def settings(self) -> dict[str, Any]:
        """Return the preset and OpenCV's version (threads do not change the result)."""
        return {"preset": self.preset, "opencv": cv2.__version__}

    def __getstate__(self) -> dict[str, Any]:
        # OpenCV objects do not pickle (data-loader workers, checkpoints); rebuild lazily instead.
        state = dict(self.__dict__)
        state["_local"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def _instance(self) -> Any:
        # One DIS object per thread: an OpenCV algorithm object must not be shared by concurrent calls.
        dis = getattr(self._local, "dis", None)
        if dis is None:
            dis = self._local.dis = cv2.DISOpticalFlow_create(PRESETS[self.preset])
        return dis

    def _compute(self, image_t: torch.Tensor, image_prev: torch.Tensor, batch: Any) -> torch.Tensor:
        if self.num_threads is not None and cv2.getNumThreads() != self.num_threads:
            cv2.setNumThreads(self.num_threads)
        gray_t, gray_prev = to_gray_uint8(image_t), to_gray_uint8(image_prev)
        b, h, w = gray_t.shape
        out = np.empty((b, h, w, 2), dtype=np.float32)

        def pair(i: int) -> None:
            out[i] = self._instance().calc(gray_t[i], gray_prev[i], None)

        thread_map(pair, b, self.pair_workers)
        return torch.from_numpy(out).permute(0, 3, 1, 2)

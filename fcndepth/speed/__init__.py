"""Speed: the developer tools and the speed code that is not an op's own, in one place.

- Measuring: FLOP counting (``flops``), matrix-multiply peaks (``peaks``), inference backends (``backends``),
  timing (``timing``, ``bench``), the real-time pipeline (``pipeline``), report tables (``report``), and the
  per-image Pillow / numpy / OpenCV references the corruption benchmarks time ours against (``references``).
  The ``bench_*`` and ``benchmark`` tasks are their entry points (docs/performance.md, "Developer tools").
- Deploying: export (``export``).
- Process-wide and model-wide speed switches: the shared thread pool of the CPU engines (``threads``), the
  ``runtime`` settings the entry point applies (``runtime``), the CPU bf16 ReLU swapped in by
  ``fcndepth.inference.prepare_model`` (``relu``). The corruption ops' CPU engines are in ``fcndepth.augment._cpu``.

Each measuring module is usable on any ``nn.Module`` that maps a (B, C, H, W) tensor to a tensor.
"""

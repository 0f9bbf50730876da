"""Speed: FLOP counting, matrix-multiply peaks, inference backends, timing, the real-time pipeline, export, and
the shared thread pool of the CPU engines (``threads``).

The benchmark task (``fcndepth.tasks.benchmark``) and the export task (``fcndepth.tasks.export``) are built
from these modules; each is usable on any ``nn.Module`` that maps a (B, C, H, W) tensor to a tensor.
"""

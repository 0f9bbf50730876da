# The sweep's throughput (frames × conditions per second, flow and model included) against the KITTI-C
# workflow (corrupted frames written to PNG by a per-image Pillow/numpy loop, then each folder evaluated) on the
# same frames and model, in the same run. Prints and writes bench_sweep.{md,csv,tex,json}. See docs/robustness.md.
#   python -m fcndepth task=bench_sweep [ckpt=PATH]
name: bench_sweep
split: test
max_frames: 16
batch_size: 8
# One untimed batch through every condition first (first-call costs are paid by neither workflow).
warmup: true
# Timed runs of each workflow, alternating (sweep, KITTI-C, sweep, ...); the table reports the fastest of each.
repeats: 2
# auto | fp32 | bf16 (both workflows run at this precision)
precision: auto
# Conditions with a per-image reference (Gaussian blur, darkening, gamma, contrast); the clean frames come first.
corruptions:
  - name: gaussian_blur
    param: radius_px
    values: [1, 2, 3, 5, 7, 10]
    column: blur_radius_px
    label: Gaussian blur radius (px)
    clean_value: 0
  - paper_dark

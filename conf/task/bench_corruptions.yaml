# Speed of every corruption at every severity: images/s of the batched ops (on cfg.device) next to a per-image
# Pillow / numpy / OpenCV reference on the CPU, same frames, same run. Writes bench_corruptions.{md,csv,json}.
name: bench_corruptions
# Frame size and images per timed call (batch_size / 2 pairs, the way sweeps call a corruption).
height: 375
width: 1242
batch_size: 8
# Corruption names (conf/corruption); null = every one with severity levels, plus the paper presets.
corruptions: null
severities: [1, 2, 3, 4, 5]
include_presets: true
# Timed repetitions per case (the table reports the best and the median) after one warm-up call; ours and the
# reference alternate, so that both see the same machine state.
repeats: 5
# torch intra-op threads; null = torch's default (all cores).
threads: null
# Source frame: a path, or null = a KITTI frame from ../shared/data if present, else scikit-image's astronaut.
image: null
# Skip the per-image reference (for a GPU-only run, say).
reference: true
seed: ${seed}

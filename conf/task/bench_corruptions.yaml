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
# Source frame: a path, or null = the first frame of image_folder if it has one, else scikit-image's astronaut.
image: null
# KITTI frames to take the source frame from (relative to the working folder; null: none).
image_folder: ${paths.kitti_object}/image_2
# Skip the per-image reference (for a GPU-only run, say).
reference: true
seed: ${seed}

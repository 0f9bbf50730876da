# @package _global_
# The long recipe (docs/training.md, "sim2real"): train on a large, car-heavy virtual city only, then score
# the checkpoint on the synthetic test split (car and drone sequences apart) and on real KITTI frames, beside
# the flat road. At most an hour on 2 CPU cores; the same config runs on a GPU or under torchrun.
#   python -m fcndepth +experiment=sim2real
#   python -m fcndepth +experiment=sim2real hydra.run.dir=RUN trainer.resume=auto    # continue a killed run
# Real frames: $KITTI_OBJECT_ROOT (the KITTI object layout), else ../shared/data/kitti_object; the table is
# left out where neither exists.
defaults:
  - override /task: train_eval
  - override /model: fcn_flow_prior_skip

data:
  # 225 training sequences of 20 frames (4,500 frames), disjoint seeds per split.
  sequences:
    train: 225
    val: 4
    test: 8
  # KITTI is a car camera: most sequences are driven; drones keep the network honest about pitch and height.
  drone_fraction: 0.2

trainer:
  epochs: 3
  hflip_prob: 0.5
  static_pair_prob: 0.3
  checkpoint_every_steps: 250
  tensorboard: true

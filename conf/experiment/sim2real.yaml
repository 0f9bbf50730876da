# @package _global_
# The long recipe (docs/training.md, "sim2real"): train on a large virtual city of car sequences only, then score
# the checkpoint on the synthetic test split and on real KITTI frames, beside the flat road. 30-40 minutes on
# 2 CPU cores (at most an hour); the same config runs on a GPU or under torchrun.
#   python -m fcndepth +experiment=sim2real
#   python -m fcndepth +experiment=sim2real hydra.run.dir=RUN trainer.resume=auto    # continue a killed run
# Real frames: $KITTI_OBJECT_ROOT (the KITTI object layout), else ../shared/data/kitti_object; the table is
# left out where neither exists.
#
# The network is the main job's vertical world (fcn_flow_vw) without its residual: depth comes from the ground
# mask and the geometry alone, so that more training teaches where the ground is and not the city's own depth
# corrections (with the residual, longer runs fit the city and lose the real frames; docs/training.md). Half of
# the sequences are residential districts and half of the training pairs are recoloured, for variety.
# Its sky has a score of its own (model.vertical_sky): an upright surface the network is unsure of no longer fades
# to the far depth with its height (three seeds: real RMSE 7.62 m against 8.60, delta1 0.671 against 0.680).
# Its city has people on the sidewalks (data.world.pedestrian_density; KITTI labels pedestrians among its road users
# and the city had none): three seeds each, real delta1 0.679 against 0.671, the road users 0.272 against 0.292.
# Until 2026-12-18 this recipe was fcn_flow_prior_skip with 20 % drone flights (real delta1 0.485).
defaults:
  - override /task: train_eval
  - override /model: fcn_flow_vw

model:
  vertical_residual: false
  vertical_sky: true

data:
  # 225 training sequences of 20 frames (4,500 frames), disjoint seeds per split.
  sequences:
    train: 225
    val: 4
    test: 8
  # KITTI is a car camera, and the vertical world assumes one 1.65 m above a level road: no drone flights.
  drone_fraction: 0.0
  residential_fraction: 0.5
  world:
    pedestrian_density: 0.3

trainer:
  epochs: 3
  hflip_prob: 0.5
  static_pair_prob: 0.3
  recolour_prob: 0.5
  checkpoint_every_steps: 250
  tensorboard: true

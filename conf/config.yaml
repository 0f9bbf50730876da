# The root config. One group per swappable part; `experiment` stays out of this list so that
# `+experiment=NAME` works. See README.md ("Config groups") for every option.
defaults:
  - task: train_eval
  - paths: default
  # metrics before data: a data option may bring its own protocol (data=kitti_object overrides it with kitti_garg).
  - metrics: default
  - data: virtual_city
  - model: fcn_flow_vw
  - flow: dis
  - loss: log_rmse
  - trainer: default
  # Obstacle measures (object distances, sector alarms) wherever the data has their truth; "~obstacles": off.
  - obstacles: default
  - augment: none
  # Real frames scored in every report beside the split (conf/real/): KITTI object-layout frames from
  # $KITTI_OBJECT_ROOT or ../shared/data/kitti_object where one exists (else left out); "~real": never.
  - real: kitti_object
  - hydra: default
  - _self_

# Global seed: data order, initialisation, corruption parameters.
seed: 0
# auto | cpu | cuda | cuda:N
device: auto
# Process-wide settings the entry point (python -m fcndepth) applies before the task (fcndepth/speed/runtime.py).
runtime:
  # Keep freed CPU memory in the process (glibc mallopt) so large temporary tensors reuse pages instead of
  # page-faulting fresh ones: 2-4x faster corruption and sweep passes on CPU; peak memory is kept until exit.
  # false leaves the C library's defaults.
  malloc_keep_freed: true
# The option chosen in each config group ({model: fcn_flow_prior, ...}): the entry point copies Hydra's runtime
# choices here, and checkpoints record them. Read with fcndepth.options.chosen(cfg, group).
choices: {}
# A checkpoint to evaluate / sweep / export / fine-tune from; null = the run's own or a cached default.
ckpt: null
# How flow is scaled for the network (fcndepth/flow/normalize.py); stored in checkpoints and exports.
flow_input:
  _target_: fcndepth.flow.normalize.FlowNormalization
  scale_rel_width: 0.05
  clip: 1.0

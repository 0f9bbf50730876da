# The main job's trainer, sized so that `python -m fcndepth` (data generation included) stays under 10 minutes
# on 2 CPU cores without bf16 (docs/training.md, "Measured"): 2 epochs of the 1,000-frame default set. Adam at
# the paper's 1e-3, divided by 10 at 60 % and 85 % of the steps: in this budget the paper's SGD (trainer=paper)
# stays near the median-depth baseline.
_target_: fcndepth.training.settings.TrainerSettings
epochs: 2
batch_size: 8
# sgd (the paper's, with momentum) | adam
optimizer: adam
lr: 1.0e-3
momentum: 0.9
weight_decay: 0.0
# step | cosine | constant
lr_schedule: step
lr_milestones: [0.6, 0.85]
lr_gamma: 0.1
lr_min_factor: 0.01
warmup_steps: 0
grad_clip_norm: null
# auto (bf16 autocast + channels_last where the CPU or GPU has it, else fp32) | bf16 | fp32
precision: auto
num_workers: 0
val_every_epochs: 1
# best.pt keeps the epoch with the lowest validation loss (or e.g. monitor=delta1 monitor_mode=max)
monitor: loss
monitor_mode: min
# Also write checkpoints/last.pt every N optimiser steps (null: at the end of each epoch only).
checkpoint_every_steps: null
# null | auto (checkpoints/last.pt of this run folder, see docs/training.md) | PATH
resume: null
# A fresh run (resume null, or auto with no last.pt yet) refuses a folder that already holds checkpoints/last.pt
# or best.pt (continue with trainer.resume=auto, or pick a new hydra.run.dir); true replaces them.
overwrite: false
progress: true
log_every_steps: 1
# Training pairs mirrored left to right (frames, depth, K, exact flow and pose together).
hflip_prob: 0.5
# Training pairs shown without motion (previous frame = current frame), so that a flow model also predicts
# depth on single frames; fcndepth/training/pairs.py.
static_pair_prob: 0.3
# Training pairs given another channel order, hue and saturation, the same for both frames (domain
# randomisation of the city's palettes; fcndepth/training/pairs.py). 0: off (docs/training.md has what it bought).
recolour_prob: 0.0
# Also write a TensorBoard log in <run>/tensorboard (needs the optional extra: pip install -e ".[tensorboard]").
tensorboard: false
# Share of training pairs zoomed into a random window (crop and resize back, K adjusted, flow scaled) and the
# largest zoom (fcndepth.training.pairs.zoom_pairs; docs/training.md).
zoom_prob: 0.0
max_zoom: 1.3
# Share of the training pairs with motion whose image a flow network sees as a flat grey (modality dropout: it
# must read depth from the flow there; fcndepth.training.pairs.blank_images; docs/training.md).
image_drop_prob: 0.0
# Keep an exponential moving average of the weights with this decay (e.g. 0.99: about the last 100 steps) and give
# it to validation, best.pt and inference (fcndepth.training.ema; docs/training.md). null: the last step's weights.
ema_decay: null
# Weight of the ground mask's cross-entropy against the rendered classes, for networks with model.vertical_world
# (fcndepth.models.vertical; docs/models.md); the other networks have no ground mask and ignore it.
ground_weight: 1.0
# Weight of the road tilt's loss against the camera's true roll and pitch, for networks with model.vertical_tilt
# (fcndepth.models.vertical.tilt_loss). 0: the tilt learns from the depth loss alone (at 1.0 the main job's head
# learnt the mean tilt and lost real delta1, docs/training.md); data without the truth (road_tilt) has no term.
tilt_weight: 0.0

# The paper's image network that knows where each pixel looks (docs/models.md): the three camera-aware
# input channels (ray coordinates from K, the depth of a level ground plane 1.65 m below the camera) and a
# residual over that flat road, so that the untrained network predicts the flat road and training learns
# where the world departs from it.
_target_: fcndepth.models.fcn.DepthFCN
inputs: image
widths: [64, 128, 256, 256, 512]
decoder_widths: [256, 128]
skip: false
min_depth_m: 0.5
max_depth_m: 200.0
camera_channels: true
camera_height_m: 1.65
ground_prior: true
# The prior's depth at and above the horizon (the KITTI protocol's cap).
ground_prior_far_m: 80.0
# Normalisation after each convolution but the last: none (the paper's) | batch | instance | ibn (docs/models.md).
norm: none
# While training, perturb the feature statistics after the first three encoder stages: none | mixstyle (mix each
# image's style with another's) | dsu (move it by the batch's spread); no weights, evaluation untouched
# (docs/models.md).
style_aug: none
style_aug_p: 0.5
# Depth through the vertical world instead of the flat-road residual: the network says which pixels are ground
# (or sky), every other pixel stands upright on the first ground pixel below it (fcndepth/models/vertical.py;
# needs ground_prior: false; car cameras, like road_anchor).
vertical_world: false

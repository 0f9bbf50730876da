# fcn_flow_prior with the skip connections (docs/models.md): encoder features at 1/8 and 1/4 resolution
# concatenated into the decoder, for sharper object outlines (the variant the paper tried and dropped for
# speed; +21 % FLOPs). The model of +experiment=sim2real.
_target_: fcndepth.models.fcn.DepthFCN
inputs: image+flow
widths: [64, 128, 256, 256, 512]
decoder_widths: [256, 128]
skip: true
min_depth_m: 0.5
max_depth_m: 200.0
camera_channels: true
camera_height_m: 1.65
ground_prior: true
# The prior's depth at and above the horizon (the KITTI protocol's cap).
ground_prior_far_m: 80.0

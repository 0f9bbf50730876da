# fcn_flow_fast with the main job's camera cues (docs/models.md): the three camera-aware input channels from K
# and a residual over the flat road, through the same CameraCues as fcn_flow_prior. Half the paper's widths,
# sub-pixel decoder, skip connections: about 1.8 GFLOP at 128x416 against fcn_flow_prior's 4.4.
_target_: fcndepth.models.fast.FastDepthFCN
inputs: image+flow
widths: [32, 64, 128, 128, 256]
decoder_widths: [128, 64]
skip: true
separable: false
min_depth_m: 0.5
max_depth_m: 200.0
camera_channels: true
camera_height_m: 1.65
ground_prior: true
ground_prior_far_m: 80.0
street_half_width_m: 0.0
road_anchor: false

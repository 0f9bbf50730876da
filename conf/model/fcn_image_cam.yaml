# fcn_image with the three camera-aware input channels (fcndepth/models/camera.py): the single-frame network
# that knows where each pixel looks. docs/models.md.
_target_: fcndepth.models.fcn.DepthFCN
inputs: image
widths: [64, 128, 256, 256, 512]
decoder_widths: [256, 128]
skip: false
min_depth_m: 0.5
max_depth_m: 200.0
camera_channels: true
camera_height_m: 1.65

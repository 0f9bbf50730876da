# fcn_flow with the three camera-aware input channels (fcndepth/models/camera.py): per-pixel ray coordinates
# from K and the depth of a level ground plane 1.65 m below the camera, so that the network knows where each
# pixel looks, for any focal length. docs/models.md.
_target_: fcndepth.models.fcn.DepthFCN
inputs: image+flow
widths: [64, 128, 256, 256, 512]
decoder_widths: [256, 128]
skip: false
min_depth_m: 0.5
max_depth_m: 200.0
camera_channels: true
camera_height_m: 1.65

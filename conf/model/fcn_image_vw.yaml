# The paper's image network over the vertical world (docs/models.md): the camera channels of
# fcn_image_prior, and a last layer that says which pixels are ground or sky; every other pixel stands upright on
# the first ground pixel below it in its column, at the flat road's depth there (fcndepth/models/vertical.py),
# plus a residual. The trainer supervises the ground mask with the rendered classes (trainer.ground_weight).
# For car cameras 1.65 m above a level road: train it on car sequences (data.drone_fraction=0).
_target_: fcndepth.models.fcn.DepthFCN
inputs: image
widths: [64, 128, 256, 256, 512]
decoder_widths: [256, 128]
skip: false
min_depth_m: 0.5
max_depth_m: 200.0
camera_channels: true
camera_height_m: 1.65
ground_prior: false
# The depth of ground-or-sky pixels at and above the horizon (the KITTI protocol's cap).
ground_prior_far_m: 80.0
street_half_width_m: 0.0
road_anchor: false
norm: none
style_aug: none
style_aug_p: 0.5
vertical_world: true
# Add the last layer's residual score to the vertical world's depth; false: the ground mask and the geometry alone.
vertical_residual: true
# Tilt the vertical world's road by the camera's roll and pitch as the network reads them from the image (a linear
# layer on the bottleneck's mean; fcndepth.models.camera.tilted_road_depth); false: a level road.
vertical_tilt: false
# Where an upright pixel meets the road: centre (of the first ground pixel below it) | edge (that pixel's top edge,
# half a row higher: where the two rows meet; fcndepth.models.vertical.VerticalWorld).
vertical_contact: centre
# A separate sky score (docs/models.md): the ground logit means ground alone, and each pixel takes the far depth
# with its own sky probability, so that an upright surface the network is unsure of does not fade to far with its
# height. false: sky and ground are one "takes the prior" score.
vertical_sky: false

# Real KITTI frames scored after every evaluation, in their own table of the report (report.md "Real frames",
# results_real.*, metrics.json "real", figures/qualitative_real.png): a folder in the KITTI object layout
# (image_2, velodyne, calib; label_2 and prev_2 when present), ground truth from the LiDAR scans.
#   python -m fcndepth real=kitti_object real.data.root=/path/to/kitti_object/training
# The default root is $KITTI_OBJECT_ROOT, else the project's shared sample beside the checkout.
data:
  _target_: fcndepth.data.kitti_object.KittiObjectSource
  root: ${paths.kitti_object}
  # The network's resolution; predictions are resized back to each frame's own size for the metrics.
  height: ${data.height}
  width: ${data.width}
  fit: resize
  max_depth_m: 80.0
  gt_resolution: full
# The standard KITTI protocol (monodepth2's): 1e-3 < gt < 80 m, Garg crop, metric depth, mean over images.
metrics:
  _target_: fcndepth.eval.metrics.DepthEvaluator
  min_depth_m: 0.001
  max_depth_m: 80.0
  crop: garg
  median_scaling: false
  averaging: per_image
# Reference rows beside the model (conf/model names; median_depth needs a training split and is left out).
references: [ground_plane, street_canyon]
# Frames of the object benchmark differ in size (1224x370 to 1242x375), so they are scored one at a time.
batch_size: 1
num_examples: 4
# true (the default, so that the main job runs anywhere): a missing folder prints a line and the table is left
# out; false: it is an error (set it when the real frames must be there).
skip_missing: true

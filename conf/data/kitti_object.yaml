# A KITTI object-benchmark folder (image_2/, velodyne/, calib/, optional label_2/ and prev_2/), e.g. the
# benchmark's training/ folder or the 8-frame sample in ../shared/data/kitti_object, as one test split with
# sparse LiDAR ground truth projected into camera 2 (docs/kitti.md, "KITTI object benchmark folders").
#   python -m fcndepth task=evaluate data=kitti_object data.root=/path/to/object/training ckpt=PATH
# (frames of different sizes are scored one at a time: their ground truth keeps each frame's size)
# Real KITTI frames are scored with the KITTI protocol (conf/metrics/kitti_garg.yaml: 1e-3..80 m, Garg crop),
# not the virtual city's; a metrics=NAME on the command line still picks another.
defaults:
  - override /metrics@_global_.metrics: kitti_garg
  - _self_

_target_: fcndepth.data.kitti_object.KittiObjectSource
# The folder holding image_2/, velodyne/, calib/ (or set KITTI_OBJECT_ROOT).
root: ${oc.env:KITTI_OBJECT_ROOT,null}
# Network resolution (multiples of 16; the virtual city's 128x416 by default, so that its models see the same
# focal length in pixels) and how frames are brought to it: resize | crop_bottom | crop_center.
height: 128
width: 416
fit: resize
# Far limit of the ground truth (LiDAR points farther away are invalid) and the evaluation cap.
max_depth_m: 80.0
# full: depth/valid at the frame's own resolution (the standard protocol: the evaluator resizes predictions
# to it); frames differ in size (1224x370 to 1242x375), so they are evaluated one at a time. network: at the input
# resolution (batches stack; what training reads).
gt_resolution: full
# Canvas of depth_full / valid_full (full-resolution ground truth, padded so batches stack).
full_height: 376
full_width: 1242
# Stems of the frames to use, in that order (e.g. ["000001", "000004"]; a bare number is the six-digit
# index); null: every image_2/*.png in sorted order.
frames: null
name: kitti_object

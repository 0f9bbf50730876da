# @package _global_
# paper_kitti's protocol (Tables 3 and 4: bottom half, 40 m and 200 m, the same three networks) on the KITTI
# object frames of data=kitti_object, so that it runs without KITTI raw: by default the 8 labelled frames shared
# beside the checkout ($KITTI_OBJECT_ROOT, else ../shared/data/kitti_object). Their ground truth is the sparse
# LiDAR scan (no dense fill), and they have no previous frame, so the flow network sees each frame as its own
# previous one (zero motion): the image against image + flow comparison of Table 3 is not the paper's there.
#   python -m fcndepth +experiment=paper_kitti_real [data.root=KITTI_OBJECT_FOLDER]
# Time on 2 CPU cores, an estimate (not a measurement): with paper_t1 and paper_t2 run before, under a minute of
# scoring plus the start of three jobs (1-2 min); without them add 4-8 min of training per network.
defaults:
  - paper_kitti
  - override /data: kitti_object
  - _self_

data:
  root: ${paths.kitti_object}
  # LiDAR points to 200 m count (the source's default keeps 80 m), so that the 200 m protocol is the paper's.
  max_depth_m: 200.0

task:
  experiment: paper_kitti_real

# @package _global_
# The paper's Table 5 in its own setting, as far as this machine has it: the 200 m network (paper_t2's fcn_flow,
# log-RMSE loss; paper_nets/flow_200m, cached or trained first), scored on real KITTI frames with the paper's
# 200 m protocol (bottom half), plain, blurred (radius 3 and 10) and darkened. The frames are the KITTI object
# frames of data=kitti_object (by default the 8 shared ones: sparse LiDAR, no previous frame, so the flow network
# sees zero motion); the paper used the Eigen split of KITTI raw. Both frames of a pair get the same corruption.
# One job (a multirun, for the aggregate); the multirun folder gets paper_table5.* (docs/paper.md).
#   python -m fcndepth +experiment=paper_robustness_real [data.root=KITTI_OBJECT_FOLDER]
# Time on 2 CPU cores, an estimate (not a measurement): under a minute with paper_t2 run before; without it add
# 4-8 min of training.
defaults:
  - paper_kitti_real
  - _self_

hydra:
  sweeper:
    params:
      +experiment/paper_nets: flow_200m

task:
  experiment: paper_robustness_real
  corruptions: [paper_blur3, paper_blur10, paper_dark]

paper_tables:
  - table: table5
    by: condition
    columns:
      clean: plain
      paper_blur3: blur3
      paper_blur10: blur10
      paper_dark: dark

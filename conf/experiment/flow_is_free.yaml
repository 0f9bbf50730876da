# @package _global_
# The flow-is-free test (issue 15): is the flow input a robustness cost? The same checkpoint swept three times,
# with the flow recomputed by DIS from the corrupted frames (what a robot has), with the exact flow of the
# rendered pair (corruption-proof, an upper bound), and with zero flow (no motion: how much the network uses the
# flow at all). Conditions: the paper's Table 5 (blur radius 3 and 10, darkened) and every corruption at
# severity 5, where recomputed flow degrades most. A multirun (one job per flow) with the aggregate table and
# summary (mean DEE, mRR, clean δ1) in the multirun folder.
#   python -m fcndepth +experiment=flow_is_free ckpt=PATH
# Time on 2 CPU cores: about 2 minutes a job with a trained checkpoint (80 test frames × 20 conditions).
defaults:
  - override /task: sweep

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      flow: dis,gt,zero
  callbacks:
    aggregate:
      _target_: fcndepth.eval.aggregate.AggregateCallback

task:
  experiment: flow_is_free
  corruptions:
    - paper_blur3
    - paper_blur10
    - paper_dark
    - name: all
      severities: [5]
  baseline: ground_plane

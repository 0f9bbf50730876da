# The paper's log RMSE plus grad_weight times MegaDepth's multi-scale gradient-matching term (Li and Snavely,
# CVPR 2018) on R = ln p - ln g: it asks for depth edges where the ground truth has them, whatever the scale.
_target_: fcndepth.losses.LogRMSEGradLoss
grad_weight: 0.5
scales: 4
min_depth_m: ${model.min_depth_m}
max_depth_m: ${model.max_depth_m}

# Where data, caches and runs go. Relative paths are relative to the folder you start from.
root_dir: .
# Generated datasets and caches (flow, default checkpoints); override with FCNDEPTH_DATA_DIR or paths.data_dir=...
data_dir: ${oc.env:FCNDEPTH_DATA_DIR,data}
cache_dir: ${paths.data_dir}/cache
# Parent of every run folder.
log_dir: ${oc.env:FCNDEPTH_LOG_DIR,outputs}
# This run's folder (Hydra's); tests set it to a temporary folder.
output_dir: ${hydra:runtime.output_dir}
# Real KITTI frames in the object layout (image_2/, velodyne/, calib/, label_2/): $KITTI_OBJECT_ROOT, else the
# project's shared sample beside the checkout. The real-frame tables, paper_kitti_real and bench_corruptions read it.
kitti_object: ${oc.env:KITTI_OBJECT_ROOT,../shared/data/kitti_object}

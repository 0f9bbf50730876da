# @package _global_
# Training runs side by side (eval/run_comparison.py): synthetic (car split) and real-frame delta<1.25 against
# the training images seen and the training time, as compare_runs.{md,csv} and compare_runs.png in this run's
# folder. The numbers are the runs' own metrics.json, nothing is recomputed.
#   python -m fcndepth task=compare_runs 'runs=[outputs/a,outputs/b]' ['labels=[a,b]']
task:
  name: compare_runs
  # Time each run's checkpoints/best.pt at batch 1 (the network alone, on the fastest of `backends`) and add
  # latency_accuracy.png: real-frame delta<1.25 against latency, the paper's 300 Hz marked.
  #   python -m fcndepth task=compare_runs 'runs=[...]' task.latency.enabled=true
  latency:
    enabled: false
    backends: [eager_fp32, channels_last_fp32, onnxruntime_fp32]
    runs: 50
    warmup: 10
    threads: 2
# Run folders (train_eval outputs: metrics.json, train.json, .hydra/config.yaml).
runs: []
# Names shown in the table and the figure (default: the folder names).
labels: null

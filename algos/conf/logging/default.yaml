updates_per_chunk: 10   # jitted updates between host-side logging and checkpoints
progress: true
tensorboard: true
checkpoint: true
keep_checkpoints: 2
plot: true
runs_root: runs

# The initial barrier on hold labels: bottles-4@r007, where a sample is unsafe when standing still
# for 10 control steps after its move would let the object reach 15 deg (dcbf relabel --hold 10).
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_epochs: 12
  log_every_n_steps: 20
  default_root_dir: runs/bottles4-hold10-initial
  enable_progress_bar: true
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: bottles4-hold10-initial
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/balanced_acc
        mode: max
        save_last: true
        filename: "best-{epoch:02d}"
model:
  barrier:  # its history is the data's (linked in recipes/train.py)
    type: dcbf-lstm
    lstm_hidden: 64
    lstm_layers: 1
    robot_hidden: [64, 64]
    head_hidden: [128, 64]
  eta_s: 1.0
  eta_u: 1.0
  eta_d: 1.0
  gamma: 0.1
  sigma: 0.01
  lr: 0.001
data:
  dataset: datasets/bottles-4
  version: r007
  history: 10
  free_space_keep: 0.1
  val_fraction: 0.15
  batch_size: 1024
  balance: true
  seed: 0

# The initial geometry-aware barrier: datasets/mixed-6@r006, six scene families (bottles, thin-tall,
# short-jars, mixed, shelf, clusters; 200 episodes of 6 objects each), relabelled by a 25-step
# (1 s) hold, the hold that sees a tall, thin object's slower fall through. It reads each
# object's geometry: x, y, dz (centre height above resting), tilt, radius, height and push
# (push height / object height). Regenerate the data first (datasets/mixed-6-sample/README.md):
#   dcbf collect --out datasets/mixed-6 --family bottles thin-tall short-jars mixed shelf clusters \
#       --objects 6 --area 0.6 0.6 --episodes 200 --workers 2 --seed 0
#   dcbf relabel --dataset datasets/mixed-6 --hold 25 --workers 2
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_epochs: 12
  log_every_n_steps: 20
  default_root_dir: runs/mixed-initial
  enable_progress_bar: true
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: mixed-initial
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
    object_features: [x, y, dz, tilt, radius, height, push]
  eta_s: 1.0
  eta_u: 1.0
  eta_d: 1.0
  gamma: 0.1
  sigma: 0.01
  lr: 0.001
data:
  dataset: datasets/mixed-6
  version: r006
  history: 10
  free_space_keep: 0.1
  val_fraction: 0.15
  batch_size: 1024
  balance: true
  seed: 0

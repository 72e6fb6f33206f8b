# The initial heading-invariant, perception-hardened geometry-aware barrier (issues 23 and 24):
# the data, features and sizes of mixed-initial (datasets/mixed-6@r006, six scene families of 6
# objects, relabelled by a 25-step hold), read in the canonical object frame (barriers.frames:
# turned to the robot's position, mirror removed), half of each training batch seen through
# perception (position noise of a std drawn up to 5 mm, tilt noise up to 1.5 degrees, the
# history up to one step late; labels stay the true physics), and safe free-space samples asked
# for B >= 0.2 (free_margin), above the filter's margin of 0.1, so the nominal is kept there.
# Regenerate the data first (datasets/mixed-6-sample/README.md):
#   dcbf collect --out datasets/mixed-6 --family bottles thin-tall short-jars mixed shelf clusters \
#       --objects 6 --area 0.6 0.6 --episodes 200 --workers 2 --seed 0
#   dcbf relabel --dataset datasets/mixed-6 --hold 25 --workers 2
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_epochs: 12
  log_every_n_steps: 20
  default_root_dir: runs/mixed-canonical-initial
  enable_progress_bar: true
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: mixed-canonical-initial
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
    frame: canonical
  eta_s: 1.0
  eta_u: 1.0
  eta_d: 1.0
  gamma: 0.1
  sigma: 0.01
  lr: 0.001
  free_margin: 0.2
data:
  dataset: datasets/mixed-6
  version: r006
  history: 10
  free_space_keep: 0.1
  val_fraction: 0.15
  batch_size: 1024
  balance: true
  seed: 0
  noise_pos: 0.005
  noise_tilt_deg: 1.5
  delay_steps: 1
  perturb_fraction: 0.5

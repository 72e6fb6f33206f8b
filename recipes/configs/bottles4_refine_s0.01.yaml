# Refine the initial barrier (paper Sec. V-C) with robustness margin sigma = 0.01.
name: bottles4-refined-s0.01
dataset: datasets/bottles-4
start: bottles4-initial
rounds: 3
out_dir: runs/refine
workers: 2
refine:
  band: 0.01
  steps: 4
  samples: 80
  mode: both
  seed: 0
finetune:
  epochs: 3
  lr: 0.0005
  sigma: 0.01
  batch_size: 1024
evaluation:
  objects: 40
  episodes: 10
  seed: 1000
  grid: 41

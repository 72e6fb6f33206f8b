# Refine the hold-label initial barrier with robustness margin sigma = 0.01: each round re-simulates
# near-boundary states in 8 branches (the safest control, and 7 full first steps at spread
# headings), labels the new steps by 10 steps of standing still, and fine-tunes.
name: bottles4-hold10-refined-s0.01
dataset: datasets/bottles-4
start: bottles4-hold10-initial
rounds: 4
out_dir: runs/refine
workers: 2
margin: 0.02
refine:
  band: 0.05
  steps: 1
  samples: 60
  branches: 8
  hold: 10
  mode: both
  seed: 0
finetune:
  epochs: 3
  lr: 0.0005
  sigma: 0.01
  batch_size: 1024
evaluation:
  objects: 40
  episodes: 20
  seed: 1000
  grid: 41

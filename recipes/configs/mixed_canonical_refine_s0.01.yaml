# Refine mixed-canonical-initial (heading-invariant, trained through perception noise) on its own data (datasets/mixed-6) with sigma = 0.01: each round re-simulates
# 60 near-boundary states in 8 branches, labels the new steps by a 25-step hold (as the data's
# relabelling), fine-tunes, and measures on 20 seeded 40-object scenes of the mixed family
# (seeds 1000+, apart from the benchmark's and the suite's 10000+).
name: mixed-canonical-refined
dataset: datasets/mixed-6
start: mixed-canonical-initial
rounds: 2
out_dir: runs/refine
workers: 2
margin: 0.1
refine:
  band: 0.05
  steps: 1
  samples: 60
  branches: 8
  hold: 25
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
  family: mixed

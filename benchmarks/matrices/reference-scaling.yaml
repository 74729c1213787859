# reference-scaling: how much data VGN needs — the same clutter-removal evaluation (pile, 50 rounds x 5 objects,
# 3 seeds) after training on 100, 300 and 1000 factory scenes, beside the antipodal baseline; the report draws GSR
# and DR against training scenes. The 300-scene point is the reference matrix's own (same spec, same training
# data key: generated and trained once in a shared --cache). Plan: docs/BENCHMARKS.md, "The reference matrix".
#   graspfactory bench benchmarks/matrices/reference-scaling.yaml --out results/scaling --workers 2
version: 1
name: reference-scaling
seeds: [0, 1, 2]
device: cpu
precision: auto
threads: 1
datasets:
  pile-100:
    spec: ../../scene_specs/vgn-pile.yaml
    scenes: 2
    split: test
    train: {scenes: 100, split: train}
  pile-300:
    spec: ../../scene_specs/vgn-pile.yaml
    scenes: 2
    split: test
    train: {scenes: 300, split: train}
  pile-1000:
    spec: ../../scene_specs/vgn-pile.yaml
    scenes: 2
    split: test
    train: {scenes: 1000, split: train}
models:
  antipodal: {datasets: [pile-100]}
  vgn:
    config: lite
    steps: 100000
    set: {batch_size: 8, val_fraction: 0.1, val_every: 200, val_items: 512, patience: 5, max_minutes: 8}
evaluators:
  clutter_removal: {rounds: 50, objects: 5, max_failures: 2}

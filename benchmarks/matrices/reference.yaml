# reference: every registered learned model trained on factory data until it stops improving (validation loss by
# scene, patience 5 validations, or its wall-clock budget), scored with its papers' metric(s), beside the
# baselines, 3 seeds, sized to run end to end in about 2 hours on 2 CPU cores with Ray (--workers 2).
# The plan and its arithmetic: docs/BENCHMARKS.md, "The reference matrix". Judges: graspnet_ap = graspnetAPI's,
# suction_ap = suctionnetAPI's (both checked against the tools, docs/BENCHMARKS.md).
#   graspfactory bench benchmarks/matrices/reference.yaml --out results/reference --workers 2
#   graspfactory report results/reference --out results/reference/report
version: 1
name: reference
seeds: [0, 1, 2]
device: cpu
precision: auto
threads: 1
datasets:
  # VGN's simulated clutter removal (Breyer et al. 2020): pile and packed, test-split objects; the evaluator
  # builds its own rounds from the spec, the 2 stored test scenes serve latency only
  pile:
    spec: ../../scene_specs/vgn-pile.yaml
    scenes: 2
    split: test
    train: {scenes: 300, split: train}
  packed:
    spec: ../../scene_specs/vgn-packed.yaml
    scenes: 2
    split: test
    train: {scenes: 300, split: train}
  # GraspNet-1Billion-style table-top clutter: 6-DoF AP, suction AP, rectangle accuracy
  tabletop:
    spec: ../../scene_specs/graspnet-tabletop.yaml
    scenes: 20
    split: test
    train: {scenes: 100, split: train}
models:
  random: {}
  antipodal: {}
  oracle: {}
  vgn:
    config: lite
    steps: 100000
    datasets: [pile, packed]
    set: {batch_size: 8, val_fraction: 0.1, val_every: 200, val_items: 512, patience: 5, max_minutes: 8}
  contact_graspnet:
    config: lite
    steps: 100000
    set: {val_fraction: 0.1, val_every: 100, val_items: 64, patience: 5, max_minutes: 4}
  cgt:
    config: lite
    steps: 100000
    set: {val_fraction: 0.1, val_every: 100, val_items: 64, patience: 5, max_minutes: 4}
  grconvnet:
    config: lite
    steps: 100000
    datasets: [tabletop]
    set: {val_fraction: 0.1, val_every: 100, val_items: 128, patience: 5, max_minutes: 4}
  transcnn:
    config: lite
    steps: 100000
    datasets: [tabletop]
    set: {val_fraction: 0.1, val_every: 100, val_items: 128, patience: 5, max_minutes: 4}
  sgsin:
    config: lite
    steps: 100000
    datasets: [tabletop]
    set: {val_fraction: 0.1, val_every: 100, val_items: 64, patience: 5, max_minutes: 5}
evaluators:
  clutter_removal: {rounds: 50, objects: 5, max_failures: 2, datasets: [pile, packed]}
  graspnet_ap: {top_k: 50, max_views: 4, datasets: [tabletop]}
  suction_ap: {top_k: 50, max_views: 4, datasets: [tabletop]}
  rectangle: {max_views: 4, datasets: [tabletop]}
  latency: {repeats: 20}

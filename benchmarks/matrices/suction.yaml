# suction: SuctionNet-1Billion's AP for SGSIN and the suction baseline (the oracle reads the suction labels),
# plus SGSIN's 6-DoF AP (graspnet_ap: graspnetAPI's judge), on table-top clutter, 3 seeds. suction_ap is
# suctionnetAPI's judge, suction_cup_ap the labelers' cup model (docs/BENCHMARKS.md).
#   graspfactory bench benchmarks/matrices/suction.yaml --out results/suction --workers 8
version: 1
name: suction
seeds: [0, 1, 2]
device: auto
precision: auto
threads: 1
datasets:
  tabletop:
    spec: ../../scene_specs/graspnet-tabletop.yaml
    scenes: 90
    split: test
    train: {scenes: 1000, split: train}
models:
  sgsin: {config: full}
  oracle: {}
evaluators:
  suction_ap: {top_k: 50}
  suction_cup_ap: {top_k: 50}
  graspnet_ap: {top_k: 50}
  latency: {repeats: 20}

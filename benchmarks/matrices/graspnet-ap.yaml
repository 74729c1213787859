# graspnet-ap: GraspNet-1Billion's offline AP (AP, AP0.8, AP0.4; seen / novel objects) on table-top clutter,
# for the 6-DoF models and the baselines, 3 seeds. Judges: graspnet_ap = graspnetAPI 1.2.11's own (its point hand,
# dex-net fingertip force closure on SDFs of the true meshes: numbers comparable with GraspNet-1Billion papers);
# pad_contact_ap = the same lists judged by our FCL hand and pad contacts (the labels' physics; not graspnetAPI's).
#   graspfactory bench benchmarks/matrices/graspnet-ap.yaml --out results/graspnet --workers 8
# To score on imported GraspNet-1Billion scenes instead, replace the dataset by
#   {path: out/graspnet-test.zarr, train_path: out/graspnet-train.zarr} (made by `graspfactory convert graspnet`).
version: 1
name: graspnet-ap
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
  contact_graspnet: {config: full}
  cgt: {config: full}
  sgsin: {config: full}
  vgn: {config: full}
  antipodal: {}
  random: {}
  oracle: {}
evaluators:
  graspnet_ap: {top_k: 50}
  pad_contact_ap: {top_k: 50}
  contact_coverage: {}
  latency: {repeats: 20}

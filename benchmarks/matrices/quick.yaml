# quick: every registered model (the learned ones trained for a few steps on tiny data) and the baselines
# random, antipodal and oracle, every evaluator once, on procedural primitives (no CoACD). Tests the whole
# chain in minutes on a laptop; the numbers only order the baselines (oracle >= antipodal >= random).
# graspnet_ap is graspnetAPI's judge, suction_ap suctionnetAPI's (docs/BENCHMARKS.md: both checked against the tools).
#   graspfactory bench benchmarks/matrices/quick.yaml --out results/quick
version: 1
name: quick
seeds: [0]
device: cpu
precision: auto
threads: 1
datasets:
  pile:
    spec: ../../scene_specs/quickstart.yaml
    scenes: 3
    split: test
    set: ["camera.views=2", "labels.grasps.physics=null", "objects.test_fraction=0.5"]
    train: {scenes: 4, split: train}
models:
  random: {}
  antipodal: {}
  oracle: {}
  vgn: {config: lite, steps: 20, set: {batch_size: 2}}
  grconvnet: {config: lite, steps: 20, set: {batch_size: 2}}
  transcnn: {config: lite, steps: 20, set: {batch_size: 2}}
  contact_graspnet: {config: lite, steps: 20, set: {batch_size: 2}}
  cgt: {config: lite, steps: 20, set: {batch_size: 2}}
  sgsin: {config: lite, steps: 20, set: {batch_size: 2}}
evaluators:
  latency: {repeats: 5, warmup: 1, gemm_size: 256}
  clutter_removal: {rounds: 2, objects: 3}
  graspnet_ap: {max_views: 1}
  suction_ap: {max_views: 1}
  rectangle: {max_views: 1}
  contact_coverage: {}

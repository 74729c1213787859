# quickstart: a few tiny pile scenes of procedural primitives; runs in seconds and needs no CoACD.
#   graspfactory generate scene_specs/quickstart.yaml --out out/quickstart.zarr
# Every key is documented in docs/SPECS.md.
version: 1
name: quickstart
seed: 0
scenes: 3
shard_size: 2

workspace:
  size: [0.3, 0.3, 0.3]        # m; x, y in [0, 0.3], table top at z = 0
  table_size: [0.6, 0.6]
  below_table: 0.05            # the TSDF cube reaches 5 cm below the table (VGN)

objects:
  sources:
    - {type: primitives, set: random, shapes: [box, cylinder, sphere, capsule], count: 12, seed: 0}
  count: {uniform: [2, 4]}     # objects per scene, integers 2..4
  size: {uniform: [0.04, 0.08]}   # largest extent, m
  density: 500.0               # kg/m^3
  friction: 1.0
  split: all
  decomposition: {method: convex_hull}   # primitives are convex anyway; no CoACD needed

layout:
  type: pile
  drop_area: [0.1, 0.1]
  drop_height: 0.15
  settle: {lin_tol: 0.005, ang_tol: 0.05, max_steps: 2000, timestep: 0.002}

camera:
  width: 320
  height: 240
  fx: 270.0
  fy: 270.0
  views: 2
  placement:
    type: cap
    radius: {uniform: [0.48, 0.72]}
    theta: {uniform: [0.0, 0.7854]}
    phi: {uniform: [0.0, 6.2832]}
  noise: none
  renderer: mujoco
  masks: true

tsdf: {resolution: 40, truncation_voxels: 4}
cloud: {view_voxel: 0.005, fused_voxel: 0.003, normal_radius: 0.01, max_points: 4096}

gripper: franka                # Franka Panda hand: 0.08 m opening, 0.05 m fingers (docs/LABELERS.md)
labels:
  grasps:
    sampler: {type: surface_normal, points: 40, yaws: 6}   # VGN-style candidates on the true meshes
    collision: true
    force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}
    physics: {lift: 0.1, shake: false}
  suction: {points: 512, surface: visible, cup: {radius: 0.01}}   # SuctionNet labels on the surface the cameras see
  graspness: true

# GraspNet-1Billion-like tabletop clutter: a larger table and workspace, 8-12 objects, a fixed arc of views
# (GraspNet records 256 views per scene along a fixed camera trajectory; 16 here), structured-light depth noise.
# Camera: a RealSense-D435-like 16:9 sensor at half of 1280x720 (fx = fy about 927 / 2).
version: 1
name: graspnet-tabletop
seed: 0
scenes: 200
shard_size: 20

workspace: {size: [0.6, 0.6, 0.4], table_size: [1.0, 1.0], below_table: 0.05}

objects:
  sources:
    - {type: pybullet, set: household}
    - {type: pybullet, set: random_urdfs, ids: "100-199"}
    - {type: primitives, set: random, shapes: [box, cylinder, capsule, superellipsoid, convex], count: 40, seed: 1}
  count: {uniform: [8, 12]}
  size: {uniform: [0.06, 0.14]}      # largest extent, m
  density: {uniform: [300.0, 900.0]}
  friction: {uniform: [0.6, 1.0]}
  split: train
  test_fraction: 0.2
  decomposition: {method: coacd}

layout:
  type: pile
  drop_area: [0.3, 0.3]
  drop_height: 0.25
  box_size: [0.4, 0.4]
  max_attempts: 3
  settle: {lin_tol: 0.005, ang_tol: 0.05, min_steps: 100, max_steps: 6000, timestep: 0.002}

camera:
  width: 640
  height: 360
  fx: 463.6
  fy: 463.7
  cx: 325.7
  cy: 174.8
  znear: 0.1
  zfar: 2.0
  views: 16
  placement:
    type: arc
    center: [0.3, 0.3, 0.0]
    radius: 0.7
    theta: 0.7                       # rad from vertical
    phi_start: -1.2
    phi_end: 1.2
  noise:
    type: structured_light
    depth_std: 0.001
    dropout: 0.005
    edge_threshold: 0.01
    edge_dropout: 0.3
    edge_jitter_px: 0.5
  renderer: mujoco
  rgb: false
  masks: true

tsdf: {resolution: 80, truncation_voxels: 4}     # 0.6 m / 80 = 7.5 mm voxels, as VGN
cloud: {view_voxel: 0.005, fused_voxel: 0.003, normal_radius: 0.01, max_points: 20000}

gripper: graspnet                # GraspNet's thin evaluator gripper (labels judged as GraspNet judges them)
labels:
  grasps:
    sampler: {type: grid, surface: cloud}                       # GraspNet-style views × angles × depths on visible points
    collision: true
    force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2], rule: graspnet}   # GraspNet's own rule (fingertip line, dex-net SDF); success at each object's friction
    physics: false                                         # analytic labels only, as GraspNet-1Billion
  suction: {points: 1024, surface: visible, cup: {radius: 0.01}}   # SuctionNet labels on the surface the cameras see
  graspness: true

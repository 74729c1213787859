# ACRONYM-like object-level scenes: one object resting on the table in one of its stable poses, random yaw.
# Grasps are labelled per object; a few views on a cap give observations for point-cloud models.
version: 1
name: single-object
seed: 0
scenes: 500
shard_size: 50

workspace: {size: [0.3, 0.3, 0.3], table_size: [0.6, 0.6], below_table: 0.05}

objects:
  sources:
    - {type: pybullet, set: random_urdfs, ids: "0-99"}     # widen for variety; CoACD runs once per new mesh
    - {type: pybullet, set: household}
  count: 1
  size: {uniform: [0.06, 0.14]}      # largest extent, m
  density: 150.0                     # ACRONYM's FleX density and friction
  friction: 1.0
  split: train
  test_fraction: 0.2
  decomposition: {method: coacd}

layout:
  type: single
  position: [0.15, 0.15]
  stable_pose: true
  random_yaw: true
  settle: {lin_tol: 0.005, ang_tol: 0.05, min_steps: 50, max_steps: 3000, timestep: 0.002}

camera:
  width: 640
  height: 480
  fx: 540.0
  fy: 540.0
  views: 4
  placement:
    type: cap
    radius: {uniform: [0.45, 0.65]}
    theta: {uniform: [0.3, 1.0]}
    phi: {uniform: [0.0, 6.283185307179586]}
  noise: none
  renderer: mujoco

tsdf: {resolution: 40, truncation_voxels: 4}
cloud: {view_voxel: 0.004, fused_voxel: 0.002, normal_radius: 0.01, max_points: 20000}

gripper: franka
labels:
  grasps:
    sampler: {type: antipodal, pairs: 500}                 # ACRONYM-like: many grasps per object
    collision: {approach: 0.05, table: false, geometry: mesh}   # ACRONYM: the hand against the true object mesh only
    force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}
    # ACRONYM's trial (docs/LABELERS.md): the object floats free (no gravity, no table), the hand closes at the grasp
    # to its force limit, shakes along the approach, then turns about the finger axis; held = both fingers still on
    # it. VGN's 10 % gap rule is off (a mug's 4 mm rim is a grasp). shake_angle 0.7 rad: ACRONYM's success rate on its
    # two example objects within 3 points (benchmarks/perf/acronym_agreement.py; docs/LABELERS.md has the figures).
    physics: {gravity: false, retreat: none, success_rule: both_fingers, min_width: 0.0, shake: true,
              shake_motion: acronym, shake_distance: 0.02, shake_angle: 0.7}
  suction: {points: 512, surface: visible, cup: {radius: 0.01}}   # SuctionNet labels on the surface the cameras see
  graspness: false

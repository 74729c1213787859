# VGN "packed" scenes (Breyer et al., 2020): upright objects placed one by one at random x, y, rejected on overlap.
# Recipe: 0.3 m workspace cube (including 5 cm below the table), 40^3 TSDF (7.5 mm voxels, truncation 4 voxels),
# Poisson(4)+1 objects of about 9 cm, 1-6 depth views on a spherical cap (r in [1.6, 2.4] x 0.3 m,
# polar angle in [0, pi/4]), 640x480, f = 540.
# Objects: pybullet_data random_urdfs (URDF scale 0.015), train split of ids 0-99. Widen `ids` for more
# variety (each new mesh is decomposed by CoACD once, about 5-30 s, then cached).
version: 1
name: vgn-packed
seed: 0
scenes: 1000
shard_size: 50

workspace: {size: [0.3, 0.3, 0.3], table_size: [0.6, 0.6], below_table: 0.05}

objects:
  sources:
    - {type: pybullet, set: random_urdfs, ids: "0-99"}
  count: {poisson: 4, offset: 1}
  size: {uniform: [0.07, 0.09]}      # largest extent, m (VGN packs slightly smaller objects)
  density: 500.0
  friction: 1.0
  split: train
  test_fraction: 0.2
  decomposition: {method: coacd, threshold: 0.1, max_convex_hull: 8, preprocess_resolution: 30,
                  resolution: 1000, mcts_iterations: 60, mcts_nodes: 10, mcts_max_depth: 2}

layout:
  type: packed
  margin: 0.08                       # VGN: x, y in [0.08, 0.22]
  drop_gap: 0.002
  max_attempts: 12                   # VGN stops after 12 placement attempts
  settle: {lin_tol: 0.005, ang_tol: 0.05, min_steps: 100, max_steps: 5000, timestep: 0.002}

camera:
  width: 640
  height: 480
  fx: 540.0
  fy: 540.0
  cx: 320.0
  cy: 240.0
  znear: 0.1
  zfar: 2.0
  views: {uniform: [1, 6]}           # integers 1..6
  placement:
    type: cap
    center: [0.15, 0.15, 0.0]
    radius: {uniform: [0.48, 0.72]}
    theta: {uniform: [0.0, 0.7853981633974483]}
    phi: {uniform: [0.0, 6.283185307179586]}
  noise: none
  renderer: mujoco

tsdf: {resolution: 40, truncation_voxels: 4}
cloud: {view_voxel: 0.005, fused_voxel: 0.003, normal_radius: 0.01, max_points: 20000}

# Franka's hand (its collision meshes) with VGN's finger contact: hand.urdf gives the fingers a spinning friction
# of 0.1 (our default pad torsion is 0.005 m); with it our trial agrees best with VGN's (docs/LABELERS.md)
gripper: {preset: franka, torsional_friction: 0.1}
labels:
  grasps:
    sampler: {type: surface_normal, surface: cloud, points: 120, yaws: 6}  # VGN: points of the fused cloud
    collision: true
    force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}
    # VGN's trial rules (simulation.py execute_grasp / check_success): an approach fails within 2.5 mm of anything
    # (what VGN's pybullet reports as contact), the hand retreats back along the approach when it came from within
    # 60 deg of straight down (else world-up), and a grasp holds if the hand still touches an object with the
    # fingers open > 10 % (docs/LABELERS.md, "Trial rules")
    physics: {lift: 0.1, shake: false, approach_clearance: 0.0025, retreat: vgn, success_rule: contact, min_width: 0.1,
              contact_margin: 0.0015}  # VGN's pybullet: hulls ~1.5 mm fatter (docs/LABELERS.md)
  suction: {points: 1024, surface: visible, cup: {radius: 0.01}}   # SuctionNet labels on the surface the cameras see
  graspness: true

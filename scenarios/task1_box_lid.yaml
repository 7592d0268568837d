# Task 1 of the paper: take the lid off the box, put it beside the box, put the small box into the box.
name: task1_box_lid
description: >
  Lid off the box and placed beside it; the second, smaller box into the first.
directives:
- add_model:
    name: pr2
    file: package://tai_drake/models/pr2/pr2.urdf
- add_weld:
    parent: world
    child: pr2::base_origin
- add_model:
    name: floor
    file: package://tai_drake/models/objects/floor.sdf
- add_weld:
    parent: world
    child: floor::floor
objects:
- {name: table, model: package://tai_drake/models/objects/table.sdf, fixed: true}
- {name: box, model: package://tai_drake/models/objects/box.sdf}
- {name: lid, model: package://tai_drake/models/objects/lid.sdf}
- {name: small_box, model: package://tai_drake/models/objects/small_box.sdf}
initial_state:
  robot: {base: [0.0, 0.0, 0.0], torso: 0.3}
  objects:
    table: {xyz: [0.85, 0.0, 0.0], rpy: [0, 0, 0]}
    box: {xyz: [0.72, 0.08, 0.72], rpy: [0, 0, 0]}
    lid: {xyz: [0.72, 0.08, 0.87], rpy: [0, 0, 0]}
    small_box: {xyz: [0.68, -0.42, 0.72], rpy: [0, 0, 10]}
sampling:
  robot: {x: [-0.12, 0.05], y: [-0.15, 0.15], yaw_deg: [-10, 10]}
  objects:
    box: {x: [0.66, 0.80], y: [-0.02, 0.2], yaw_deg: [-25, 25]}
    lid: {follow: box}
    small_box: {x: [0.58, 0.80], y: [-0.5, -0.36], yaw_deg: [-40, 40]}
demonstrations:
  task: [demos/task1/*.json]
success:
- {kind: inside, object: small_box, reference: box, tolerance: 0.02}
- {kind: beside, object: lid, reference: box, min_distance: 0.22, max_distance: 0.5}
- {kind: resting_on, object: lid, reference: table}
teacher:
  actions:
  - object: lid
    reference: box
    grasp: top
    modes:
    - {xyz: [0.0, 0.30, 0.0], rpy: [0, 0, 0]}
    - {xyz: [0.0, -0.30, 0.0], rpy: [0, 0, 0]}
    jitter_xyz: [0.03, 0.03, 0.0]
    jitter_yaw_deg: 15
  - object: small_box
    reference: box
    grasp: top
    modes:
    - {xyz: [0.0, 0.0, 0.01], rpy: [0, 0, 0]}
    - {xyz: [0.0, 0.0, 0.01], rpy: [0, 0, 180]}
    jitter_xyz: [0.02, 0.01, 0.0]
    jitter_yaw_deg: 4
  orders: [[lid, small_box]]
planner:
  iterations: 150
  replan_iterations: 50  # a re-plan's tree: the world is mostly solved already
  retrieve_attempts: 15
  retrieve_attempts_max: 40
  seed: 0
  action_cost: 0.02
  goal_samples: 30
  arm: r
  max_depth: 4

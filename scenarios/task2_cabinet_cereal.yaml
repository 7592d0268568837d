# Task 2 of the paper: open the cabinet door, take the cereal box out, place it next to the bowl on the table.
name: task2_cabinet_cereal
description: >
  Open the cabinet door, take the cereal box off its shelf and stand it next to the bowl on the table.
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
- {name: cabinet, model: package://tai_drake/models/objects/cabinet.sdf, fixed: true}
- name: cabinet_door
  model: package://tai_drake/models/objects/cabinet_door.sdf
  hinge: {parent: cabinet, frame: door_hinge, lower_deg: 0, upper_deg: 110}
- {name: cereal, model: package://tai_drake/models/objects/cereal.sdf}
- {name: bowl, model: package://tai_drake/models/objects/bowl.sdf, symmetry: z}
initial_state:
  robot: {base: [0.0, 0.0, 0.0], torso: 0.2}
  objects:
    table: {xyz: [0.85, 1.0, 0.0], rpy: [0, 0, 0]}
    cabinet: {xyz: [1.1, -0.8, 0.0], rpy: [0, 0, 0]}
    cabinet_door: {xyz: [0.85, -1.1, 0.02], rpy: [0, 0, 0]}
    cereal: {xyz: [0.99, -0.8, 0.75], rpy: [0, 0, 90]}
    bowl: {xyz: [0.78, 0.95, 0.72], rpy: [0, 0, 0]}
sampling:
  robot: {x: [-0.2, 0.1], y: [-0.25, 0.25], yaw_deg: [-20, 20]}
  objects:
    cereal: {x: [0.97, 1.04], y: [-0.92, -0.68], yaw_deg: [78, 102]}
    bowl: {x: [0.68, 0.95], y: [0.7, 1.2], yaw_deg: [-180, 180]}
demonstrations:
  task: [demos/task2/task_*.json]
  actions: [demos/task2/action_*.json]
success:
- {kind: rotated, object: cabinet_door, min_angle_deg: 60}
- {kind: near, object: cereal, reference: bowl, min_distance: 0.12, max_distance: 0.35}
- {kind: resting_on, object: cereal, reference: table}
teacher:
  actions:
  - object: cabinet_door
    reference: self
    grasp: handle
    modes:
    - {xyz: [0, 0, 0], rpy: [0, 0, 82]}
    jitter_yaw_deg: 7
  - object: cereal
    reference: bowl
    grasp: side
    # beside the bowl (left or right as seen from the cabinet side), standing as it stood on the shelf
    modes:
    - {xyz: [0.0, 0.2, 0.0], rpy: [0, 0, 90]}
    - {xyz: [0.0, -0.2, 0.0], rpy: [0, 0, 90]}
    jitter_xyz: [0.03, 0.05, 0.0]
    jitter_yaw_deg: 10
  orders: [[cabinet_door, cereal]]
  separate_actions: true
planner:
  iterations: 150
  retrieve_attempts: 15
  retrieve_attempts_max: 40
  seed: 0
  action_cost: 0.02
  goal_samples: 30
  arm: r
  max_depth: 4

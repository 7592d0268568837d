# Task 3 of the paper: Task 2 behind a room door. The robot starts outside the room and must open the door first.
name: task3_door_cabinet
description: >
  Task 2 behind a closed room door: open the room door, enter, open the cabinet door, take the cereal box
  out and stand it next to the bowl on the table.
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
- {name: room, model: package://tai_drake/models/objects/room.sdf, fixed: true}
- name: room_door
  model: package://tai_drake/models/objects/room_door.sdf
  hinge: {parent: room, frame: door_hinge, lower_deg: 0, upper_deg: 110}
- {name: cereal, model: package://tai_drake/models/objects/cereal.sdf}
- {name: bowl, model: package://tai_drake/models/objects/bowl.sdf, symmetry: z}
initial_state:
  robot: {base: [-1.9, 0.0, 0.0], torso: 0.2}
  objects:
    table: {xyz: [0.85, 1.0, 0.0], rpy: [0, 0, 0]}
    cabinet: {xyz: [1.1, -0.8, 0.0], rpy: [0, 0, 0]}
    cabinet_door: {xyz: [0.85, -1.1, 0.02], rpy: [0, 0, 0]}
    room: {xyz: [-0.6, 0.0, 0.0], rpy: [0, 0, 0]}
    room_door: {xyz: [-0.64, -0.45, 0.01], rpy: [0, 0, 0]}
    cereal: {xyz: [0.99, -0.8, 0.75], rpy: [0, 0, 90]}
    bowl: {xyz: [0.78, 0.95, 0.72], rpy: [0, 0, 0]}
sampling:
  robot: {x: [-2.1, -1.8], y: [-0.3, 0.3], yaw_deg: [-20, 20]}
  objects:
    cereal: {x: [0.97, 1.04], y: [-0.92, -0.68], yaw_deg: [78, 102]}
    bowl: {x: [0.68, 0.95], y: [0.7, 1.2], yaw_deg: [-180, 180]}
demonstrations:
  # Task 2's demonstrations, plus ten demonstrations of the room-door opening alone (as in the paper).
  task: [demos/task2/task_*.json]
  actions: [demos/task2/action_*.json, demos/task3/action_*.json]
success:
- {kind: rotated, object: room_door, min_angle_deg: 60}
- {kind: rotated, object: cabinet_door, min_angle_deg: 60}
- {kind: near, object: cereal, reference: bowl, min_distance: 0.12, max_distance: 0.35}
- {kind: resting_on, object: cereal, reference: table}
teacher:
  # The generator records only the room-door opening for this task; the rest is Task 2's.
  actions:
  - object: room_door
    reference: self
    grasp: handle
    modes:
    - {xyz: [0, 0, 0], rpy: [0, 0, 85]}
    jitter_yaw_deg: 6
  orders: [[room_door]]
  separate_actions: true
planner:
  iterations: 200
  retrieve_attempts: 15
  retrieve_attempts_max: 40
  seed: 0
  action_cost: 0.02
  goal_samples: 30
  arm: r
  max_depth: 5

"""The Drake world: our PR2 and the task scene in a MultibodyPlant + SceneGraph, with the kinematic and
collision queries the learner and the planner call thousands of times."""

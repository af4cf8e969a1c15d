# The rolling task with the goal distance drawn per goal (task rolling-5d: x0 = speed, angle and
# distance, 6-12 m), learned in one 5-D stage: one-stage-improved.yaml with the distance added.
# The backend's demonstrations add a kick into the goal's centre at 6 m and at 12 m to the five
# at 9 m. docs/dimension.md measures it against the staged rolling-5d-staged.yaml.
extends: one-stage-improved.yaml
task: rolling-5d
description: The rolling task with the goal 6-12 m away, drawn per goal, in one 5-D stage (one-stage-improved with the distance added).
stages:
  0:
    x0: [speed, angle, distance]
    conditions: {distance: range}

# yaml-language-server: $schema=regimen.schema.json
# The rolling task with the goal distance drawn per goal (task rolling-5d: x0 = speed, angle and
# distance, 6-12 m), learned in one 5-D stage: one-stage-improved.yaml with the distance added.
# The backend's demonstrations add a kick into the goal's centre at 6 m and at 12 m to the five
# at 9 m. Two settings follow the dimension (tuned on seed 1000, docs/dimension.md):
# * local fits of at least 12 neighbours, twice the 6 terms of an affine fit in the 5-D input
#   (one-stage-improved's 10 is twice the 5 of its 4-D input);
# * at most 25 trials per goal instead of 60: part of the goal points at the far and near ends of
#   the distance range lie out of the robot's reach for the fastest incoming balls (docs/dimension.md,
#   reach), and a goal out of reach spends its whole budget without being learned;
# and one stage may spend the episode's whole budget of 2000 trials (stage_budget 2000 instead of
# 1000), as the staged regimens may: a stage budget below it would stop one stage before them.
# docs/dimension.md measures it against the staged rolling-5d-staged.yaml.
extends: one-stage-improved.yaml
task: rolling-5d
description: The rolling task with the goal 6-12 m away, drawn per goal, in one 5-D stage (one-stage-improved with the distance added, fits of >= 12 neighbours, 25 trials per goal, 2000 trials per stage).
learner: {kind: lwr, min_neighbors: 12}
stages:
  0:
    x0: [speed, angle, distance]
    conditions: {distance: range}
    goal_budget: 25
    stage_budget: 2000

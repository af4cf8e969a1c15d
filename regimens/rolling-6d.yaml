# yaml-language-server: $schema=regimen.schema.json
# rolling-5d.yaml with the kick spot along the ball's path drawn per goal too (task rolling-6d:
# the robot takes the ball up to 0.5 m either side of the reference spot, which moves the goal
# in its frame by up to 0.5 m sideways), learned in one 6-D stage; its local fits take at least
# 14 neighbours, twice the 7 terms of an affine fit in the 6-D input.
extends: rolling-5d.yaml
task: rolling-6d
description: The rolling task with the goal 6-12 m away and the kick spot within 0.5 m along the ball's path, both drawn per goal, in one 6-D stage (fits of >= 14 neighbours, 25 trials per goal).
learner: {kind: lwr, min_neighbors: 14}
stages:
  0:
    x0: [speed, angle, distance, spot]
    conditions: {spot: range}

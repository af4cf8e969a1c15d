# yaml-language-server: $schema=regimen.schema.json
# The paper's rolling-ball task learned in four stages (section 5):
# speed, incoming angle, height, width; tolerances 0.05 m/s, 0.2 m/s, 0.3 m, 0.4 m;
# prowess 1, 1, 5, 5.
#
# Conditions: a number holds a component fixed, [low, high] draws it uniformly,
# `range` draws it over the task's declared range. A component a stage does not
# mention keeps the previous stage's setting.
task: rolling
backend: pybullet
description: Rolling ball into a FIFA goal at 9 m, four stages of staged transfer (the paper's Figure 3).
seed: 0
budget: 2000
learner:
  kind: lwr
  kernel: tricube
  degree: 1
  neighbors: press
  max_neighbors: 40
stages:
  - name: speed
    x0: [speed]
    xf: [vx, vy, vz]
    conditions:
      speed: range
      angle: 0.0
      # Kick along the outbound velocity the stage-1 demonstrations share
      # (their mean launch velocity, whatever the backend): the paper's
      # "same outbound velocity vector irrespective of its initial velocity".
      vx: demonstrated
      vy: demonstrated
      vz: demonstrated
    tolerance: 0.05
    prowess: 1
    strategy: directed-random
    demonstrations: {source: backend}
  - name: angle
    x0: [angle]
    xf: [vx, vy, vz]
    conditions:
      angle: range
    tolerance: 0.2
    prowess: 1
    strategy: directed-random
    demonstrations: {perturb: 6, scale: 0.03}
  - name: height
    xf: [z]
    conditions:
      z: [0.1, 2.3]
      y: 0.0
    tolerance: 0.3
    prowess: 5
    strategy: directed-random
    demonstrations: {perturb: 6, scale: 0.03}
  - name: width
    xf: [y]
    conditions:
      y: [-3.4, 3.4]
      z: [0.1, 2.3]
    tolerance: 0.4
    prowess: 5
    strategy: directed-random
    demonstrations: {perturb: 6, scale: 0.03}
evaluation:
  conditions: 50
  mode: random
  # goal points a ball can reach: its centre crosses at least one radius (0.11 m)
  # above the ground and inside the posts
  margin: 0.11
  tolerance: 0.4

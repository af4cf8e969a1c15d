# yaml-language-server: $schema=regimen.schema.json
# The rolling-6d task (goal distance 6-12 m and kick spot within 0.5 m along the ball's path, both
# drawn per goal) in stages: rolling-5d-staged.yaml, learned at the reference kick spot, extended
# by one projection for the added dimension. Stage 6 sees the spot and the goal point,
# (spot, y, z), and corrects yaw, loft and speed (the goal moves by up to 0.5 m sideways and
# 0.35 m in depth in the kicker's frame), averaging over speed, angle and distance.
extends: rolling-5d-staged.yaml
task: rolling-6d
description: The rolling task with the goal 6-12 m away and the kick spot within 0.5 m in six stages, rolling-5d-staged and a spot stage (spot, y, z).
stages:
  - name: speed
    x0: [speed]
    xf: [vx, vy, vz]
    conditions:
      speed: range
      angle: 0.0
      distance: 9.0
      spot: 0.0
      vx: demonstrated
      vy: demonstrated
      vz: demonstrated
    tolerance: 0.05
    prowess: 1
    mu: 0.005
    walk_step: 0.05
    goal_sampling: spread
    demonstrations: {source: backend, count: 5}
  - name: angle
    x0: [angle]
    xf: [vx, vy, vz]
    h: [yaw, loft, speed]
    conditions:
      angle: range
    tolerance: 0.2
    prowess: 1
    mu: 0.005
    walk_step: 0.05
    goal_sampling: spread
    demonstrations: {perturb: 6, scale: 0.03}
  - name: height
    x0: [speed, angle]
    xf: [z]
    h: [loft, speed]
    conditions:
      z: [0.1, 2.3]
      y: 0.0
    tolerance: 0.2
    prowess: 5
    walk_step: 0.05
    goal_sampling: spread
    demonstrations: {perturb: 6, scale: 0.03}
  - name: width
    x0: [speed, angle]
    xf: [y]
    h: [yaw]
    conditions:
      y: [-3.4, 3.4]
      z: [0.1, 2.3]
    tolerance: 0.3
    prowess: 5
    walk_step: 0.05
    goal_sampling: spread
    demonstrations: {perturb: 6, scale: 0.03}
  - name: distance
    x0: [distance]
    xf: [y, z]
    h: [yaw, loft, speed]
    # stages 3-4 see z and y too: their kick moves with the goal point this stage reaches
    base_at: achieved
    conditions:
      distance: range
    tolerance: 0.3
    prowess: 5
    walk_step: 0.05
    goal_sampling: spread
    demonstrations: {perturb: 6, scale: 0.03}
  - name: spot
    x0: [spot]
    xf: [y, z]
    h: [yaw, loft, speed]
    # stages 3-4 see z and y too: their kick moves with the goal point this stage reaches
    base_at: achieved
    conditions:
      spot: range
    tolerance: 0.3
    prowess: 5
    walk_step: 0.05
    goal_sampling: spread
    demonstrations: {perturb: 6, scale: 0.03}

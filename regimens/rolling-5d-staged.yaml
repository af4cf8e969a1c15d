# yaml-language-server: $schema=regimen.schema.json
# The rolling-5d task (goal distance 6-12 m drawn per goal) in stages: paper-4stage-improved.yaml,
# learned at the reference distance of 9 m, extended by one projection for the added dimension.
# Stage 5 sees the distance and the goal point, (distance, y, z), and corrects yaw, loft and speed
# on top of the four stages learned at 9 m (how a kick for a point of the 9 m goal must change
# to reach that point of a goal nearer or farther), averaging over the incoming ball's speed and
# angle. Because stages 3 and 4 see z and y as well, the kick they give moves with the point it
# learns to reach: it stores each correction relative to their kick for the point the ball
# reached (base_at: achieved; relative to the kick for the target, as the paper's stages do, it
# converged in none of 4 episodes on seed 1000). Everything else is paper-4stage-improved's.
# docs/dimension.md measures it against the one-stage rolling-5d.yaml.
extends: paper-4stage-improved.yaml
task: rolling-5d
description: The rolling task with the goal 6-12 m away in five stages, paper-4stage-improved at 9 m and a distance stage (distance, y, z).
stages:
  - name: speed
    x0: [speed]
    xf: [vx, vy, vz]
    conditions:
      speed: range
      angle: 0.0
      distance: 9.0
      vx: demonstrated
      vy: demonstrated
      vz: demonstrated
    tolerance: 0.05
    prowess: 1
    mu: 0.005
    walk_step: 0.05
    goal_sampling: spread
    # the five kicks at 9 m along one launch velocity (the ones at 6 and 12 m are not along it)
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

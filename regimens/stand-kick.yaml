# yaml-language-server: $schema=regimen.schema.json
# The paper's hardware trial (section 6) on the simulated arm: a ball on a stand
# is kicked, in one 2-D stage, to any point of a 2 m x 1 m goal 3 m away.
# The README's main job: trains on PyBullet in under a minute.
task: stand
backend: pybullet
description: Ball on a stand kicked to any point of a 2 m x 1 m goal at 3 m, one stage.
seed: 0
budget: 300
learner:
  kind: lwr
  kernel: tricube
  degree: 1
  neighbors: press
  max_neighbors: 40
demonstrations: {source: backend}
stages:
  - name: goal
    xf: [y, z]
    conditions:
      y: [-0.9, 0.9]
      z: [0.1, 0.9]
    tolerance: 0.05
    prowess: 5
    strategy: directed-random
evaluation:
  conditions: 30
  mode: random
  # the ball's centre cannot cross lower than its radius: points at least 0.1 m inside the mouth
  margin: 0.1
  tolerance: 0.1

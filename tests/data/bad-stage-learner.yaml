task: stand
backend: analytic
learner: {kind: lwr, max_neighbors: 20}
stages:
  - name: goal
    xf: [y, z]
    conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}
    tolerance: 0.05
    learner: {min_neighbors: 30}

task: stand
backend: analytic
stages:
  - name: goal
    xf: [y, z]
    conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}
    tolerance: 0.05
    strategy: directed-random
    creps: {epsilon: 0.5}

task: stand
backend: analytic
stages:
  - name: goal
    xf: [y, z]
    h: [yaw, lofty]
    conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}
    tolerance: 0.05

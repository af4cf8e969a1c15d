task: stand
stages:
  - name: goal
    xf: [y, z]
    conditions:
      y: [-2.0, 0.5]
      z: [0.1, 0.9]
    tolerance: 0.05

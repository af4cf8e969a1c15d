task: stand
stages:
  - name: goal
    xf: [vx, z]
    conditions: {vx: 5.0, z: [0.1, 0.9]}
    tolerance: 0.05

task: stand
stages:
  - name: goal
    xf: [y, z
    tolerance: 0.05

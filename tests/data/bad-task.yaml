task: soccer
stages:
  - name: goal
    xf: [y, z]
    tolerance: 0.05

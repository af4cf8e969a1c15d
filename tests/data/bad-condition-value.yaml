task: stand
stages:
  - name: goal
    xf: [y, z]
    conditions:
      y: [-0.9, 0.9]
      z: rnge
    tolerance: 0.05

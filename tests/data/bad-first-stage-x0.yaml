task: rolling
stages:
  - name: speed
    x0: [speed]
    xf: [vx, vy, vz]
    conditions:
      speed: range
      vx: 15.0
      vy: 0.0
      vz: 5.0
    tolerance: 0.05

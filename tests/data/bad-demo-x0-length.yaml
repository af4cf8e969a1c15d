task: rolling
demonstrations:
  - x0: [2.0]
    h: [0.0, 11.0, -0.1, 0.3]
stages:
  - name: speed
    x0: [speed]
    xf: [vx, vy, vz]
    conditions: {speed: range, angle: 0.0, vx: 15.0, vy: 0.0, vz: 5.0}
    tolerance: 0.05

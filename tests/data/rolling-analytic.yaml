# The paper's four stages on the analytic backend, for tests: the stage-1 launch
# velocity is the analytic backend's demo_launch_velocity() (16, 0, 5) m/s;
# budget kept small.
extends: ../../regimens/paper-4stage.yaml
backend: analytic
budget: 800
stages:
  0:
    conditions: {vx: 16.0, vy: 0.0, vz: 5.0}

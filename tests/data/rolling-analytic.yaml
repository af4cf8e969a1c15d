# The paper's four stages on the analytic backend, for tests: the stage-1 launch
# velocity is the analytic backend's demo_launch_velocity(); budget kept small.
extends: ../../regimens/paper-4stage.yaml
backend: analytic
budget: 800
stages:
  0:
    conditions: {vx: 15.906594047283331, vy: 0.0007200288121429477, vz: 4.978279331462129}

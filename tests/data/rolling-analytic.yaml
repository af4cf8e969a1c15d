# The paper's four stages on the analytic backend, for tests (budget kept small: 250 trials, stage 3 never
# converges; the kill-and-resume tests stop an episode 80-150 trials in).
extends: ../../regimens/paper-4stage.yaml
backend: analytic
budget: 250

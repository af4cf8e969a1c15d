# The paper's four stages on the analytic backend, for tests (budget kept small).
extends: ../../regimens/paper-4stage.yaml
backend: analytic
budget: 400

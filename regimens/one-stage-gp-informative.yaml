# yaml-language-server: $schema=regimen.schema.json
# The rolling task's default (one-stage-gp.yaml) with informative conditions: each fresh goal is, of 32
# conditions (x0 and goal point) drawn uniformly, the one where the forward model is least sure of the
# outcome of the kick it would send, among those it predicts it can reach within the tolerance
# (goal_sampling: informative with a forward model; one batched solve per goal). Chosen on root seed 8081
# from spread / informative x 8 / 32 candidates by the worst-case evaluation error; on 9091, which chose
# nothing, it did not lower the worst case (docs/informative.md, kickctl study run informative), so the
# default keeps its spread goals and this stays a variant.
extends: one-stage-gp.yaml
description: The rolling task in one stage, GP forward model, fresh conditions where the model is least sure.
stages:
  0: {goal_sampling: informative, goal_candidates: 32}

# yaml-language-server: $schema=regimen.schema.json
# The stand task's default (stand-kick-noisy-gp.yaml) with the model-based stopping rule in place of
# prowess: the stage is learned when the forward model predicts, at 64 fixed probe conditions, an
# expected outcome error below the stage's tolerance (5 cm) for at least 95% of them -- no kicks spent
# on showing it. Settings are the rule's defaults, chosen before any run (nothing tuned).
# docs/stopping.md compares it with prowess (python benchmarks/stopping.py).
extends: stand-kick-noisy-gp.yaml
description: stand-kick with tracker noise, GP forward model, stopped when the model predicts it is within tolerance.
stages:
  0: {stop: {kind: predicted-error, quantile: 0.95, at: tolerance}}

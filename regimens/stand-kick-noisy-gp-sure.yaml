# yaml-language-server: $schema=regimen.schema.json
# The stand task's default (stand-kick-noisy-gp.yaml) with the model-based stopping rule in place of
# prowess: the stage is learned when the forward model predicts a success rate of at least 95% over 64
# fixed probe conditions (the probability, under its predictive distribution, that a kick lands within the
# stage's tolerance, 5 cm), averaged over the probes -- no kicks spent on showing it. Settings are the
# rule's defaults, chosen before any run (nothing tuned).
# docs/stopping.md compares it with prowess (kickctl study run stopping).
extends: stand-kick-noisy-gp.yaml
description: stand-kick with tracker noise, GP forward model, stopped when the model predicts it is within tolerance.
stages:
  0: {stop: {kind: predicted-error, confidence: 0.95, at: tolerance}}

# yaml-language-server: $schema=regimen.schema.json
# stand-kick-noisy-gp-sure.yaml (the stand default, stopped when its forward model predicts a success rate
# of at least 95% over 64 probe conditions) with the model checked against its own kicks first: before
# each kick after the demonstrations is stored, the model predicts its outcome; the predictive spread is
# widened by the conformal median of the last 8 kicks' standardised misses (never narrowed) before the
# predicted success rate is compared with 95%. It costs no kick; the rule waits for 8 such kicks.
# calibrate's settings (8 kicks, level 0.5) were chosen on root seed 3636 (analytic backend) against 4, 6, 10
# and 16 kicks and level 0.8; docs/stopping.md's calibration curve is on another seed (kickctl study run stopping).
extends: stand-kick-noisy-gp-sure.yaml
description: stand-kick with tracker noise, GP forward model, stopped when the model, calibrated by its own recent kicks, predicts it is within tolerance.
stages:
  0: {stop: {kind: predicted-error, confidence: 0.95, at: tolerance, calibrate: {kicks: 8, level: 0.5}}}

# yaml-language-server: $schema=regimen.schema.json
# rolling-6d.yaml (distance 6-12 m and the kick spot within 0.5 m, drawn per goal, one 6-D
# stage) with the rolling default's learner (one-stage-gp.yaml's Gaussian-process forward
# model) instead of LWR; everything else is rolling-6d's. Nothing was tuned for it.
extends: rolling-6d.yaml
description: The rolling task with the goal 6-12 m away and the kick spot within 0.5 m, both drawn per goal, in one 6-D stage (rolling-6d) with the rolling default's GP forward model instead of LWR.
learner: {kind: gp-forward, starts: 4, variance_weight: 10.0}

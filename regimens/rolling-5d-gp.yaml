# yaml-language-server: $schema=regimen.schema.json
# rolling-5d.yaml (the goal 6-12 m away, drawn per goal, one 5-D stage) with the rolling
# default's learner (one-stage-gp.yaml's Gaussian-process forward model) instead of LWR:
# everything else -- 25 trials per goal, 2000 per stage, the demonstrations at 6, 9 and 12 m --
# is rolling-5d's, so that docs/dimension.md compares the learners on one regimen. Nothing was
# tuned for it (seed 1000 runs only looked at its cost).
extends: rolling-5d.yaml
description: The rolling task with the goal 6-12 m away, drawn per goal, in one 5-D stage (rolling-5d) with the rolling default's GP forward model instead of LWR.
learner: {kind: gp-forward, starts: 4, variance_weight: 10.0}

# yaml-language-server: $schema=regimen.schema.json
# The paper's four stages as improved for our scene (paper-4stage-improved.yaml) with the
# rolling default's learner (one-stage-gp.yaml's Gaussian-process forward model) in every stage
# instead of LWR; everything else is paper-4stage-improved's. Nothing was tuned for it.
# docs/dimension.md measures it against the paper's figures (346 trials, 0.35 m, 0.98 m).
extends: paper-4stage-improved.yaml
description: The paper's four stages (paper-4stage-improved) with the rolling default's GP forward model in every stage instead of LWR.
learner: {kind: gp-forward, starts: 4, variance_weight: 10.0}

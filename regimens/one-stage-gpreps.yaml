# yaml-language-server: $schema=regimen.schema.json
# The rolling task's default regimen (one-stage-gp.yaml) with its stage made a GPREPS policy
# search (issue 21; Kupcsik et al., Artificial Intelligence 2017): a linear-Gaussian policy over
# the stage's input (x0 and the wanted crossing), improved by contextual REPS on artificial
# rollouts drawn from a GP forward model (x0, h) -> (y, z) of the real ones. The stage keeps its
# name, projections, conditions, tolerance and demonstrations (the backend's kicks); the goal
# loops' fields do not apply. 195 real rollouts after the 5 demonstrations: the report's largest
# checkpoint is 200 trials. Its gpreps options are the schema's defaults.
extends: one-stage-gp.yaml
description: The rolling task in one 4-D stage, learned by GPREPS (contextual REPS on a learned GP forward model).
stages:
  - name: all
    x0: [speed, angle]
    xf: [y, z]
    conditions: {speed: range, angle: range, y: [-3.4, 3.4], z: [0.1, 2.3]}
    tolerance: 0.3
    demonstrations: {source: backend}
    strategy: gpreps
    gpreps: {rollouts: 195}

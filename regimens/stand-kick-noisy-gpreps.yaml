# yaml-language-server: $schema=regimen.schema.json
# The stand task's default regimen (stand-kick-noisy-gp.yaml: tracker noise) with its stage made a
# GPREPS policy search (issue 21; Kupcsik et al., Artificial Intelligence 2017): a linear-Gaussian
# policy over the wanted crossing, improved by contextual REPS on artificial rollouts drawn from a
# GP forward model h -> (y, z) of the real ones. The stage keeps its name, projection, conditions,
# tolerance and the regimen's five demonstrations; the goal loops' fields do not apply. 95 real
# rollouts after them (the regimen's budget is 300). Its gpreps options are the schema's defaults.
extends: stand-kick-noisy-gp.yaml
description: stand-kick with tracker noise, learned by GPREPS (contextual REPS on a learned GP forward model).
stages:
  - name: goal
    xf: [y, z]
    conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}
    tolerance: 0.05
    strategy: gpreps
    gpreps: {rollouts: 95}

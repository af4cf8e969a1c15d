# yaml-language-server: $schema=regimen.schema.json
# The rolling task's default regimen (one-stage-gp.yaml: one-stage-improved.yaml with the GP
# forward model) with only the learner swapped for contextual Bayesian optimisation in BoTorch
# (issue 21; needs the bo extra): one SingleTaskGP per outcome component over (x0, h) in a
# ModelListGP, fitted by fit_gpytorch_mll, and for each goal the h in the box that maximises
# the acquisition on -||f(x0, h) - target|| with x0 held fixed. Its settings are the schema's
# defaults for kind botorch, tuned lightly on root seed 2100 (docs/peers-tuning.md).
extends: one-stage-gp.yaml
description: The rolling task in one 4-D stage (one-stage-gp) with contextual Bayesian optimisation in BoTorch.
learner: {kind: botorch}

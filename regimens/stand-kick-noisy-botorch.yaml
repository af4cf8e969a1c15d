# yaml-language-server: $schema=regimen.schema.json
# The stand task's default regimen (stand-kick-noisy-gp.yaml: tracker noise, the GP forward
# model) with only the learner swapped for contextual Bayesian optimisation in BoTorch
# (issue 21; needs the bo extra): one SingleTaskGP per outcome component over h in a
# ModelListGP, fitted by fit_gpytorch_mll, and for each goal the h in the box that maximises
# the acquisition on -||f(h) - target|| (the stand has no x0: the context is the target alone).
# Its settings are the schema's defaults for kind botorch, tuned lightly on root seed 2100
# (docs/peers-tuning.md).
extends: stand-kick-noisy-gp.yaml
description: stand-kick with tracker noise (stand-kick-noisy-gp) with contextual Bayesian optimisation in BoTorch.
learner: {kind: botorch}

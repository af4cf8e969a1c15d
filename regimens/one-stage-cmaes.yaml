# yaml-language-server: $schema=regimen.schema.json
# The rolling task's default regimen (one-stage-gp.yaml) learned by CMA-ES on a contextual policy
# (issue 34, the evolution-strategy peer; kickctl/learning/rl.py, ContextualCMAES): the cma package's
# CMA-ES searching the 20 weights of an affine policy a = clip(W (1, s), -1, 1) of the normalised
# context s (speed, angle, y, z), each candidate scored by the mean error of 8 kicks at fresh
# contexts. It starts at the backend's nominal kick for every context. The learner is swapped and
# nothing else (see one-stage-sac.yaml); the budget is the study's 50,000 kicks (--backend analytic).
extends: one-stage-gp.yaml
description: The rolling task in one 4-D stage (one-stage-gp) learned by CMA-ES over an affine contextual policy, 50,000 kicks.
budget: 50000
learner: {kind: cmaes}

# yaml-language-server: $schema=regimen.schema.json
# The stand task's default regimen (stand-kick-noisy-gp.yaml: tracker noise) learned by CMA-ES on an
# affine contextual policy of the goal point (12 weights; see one-stage-cmaes.yaml), the learner
# swapped and nothing else. The budget is the study's 50,000 kicks (--set budget=5000 on PyBullet).
extends: stand-kick-noisy-gp.yaml
description: stand-kick with tracker noise (stand-kick-noisy-gp) learned by CMA-ES over an affine contextual policy, 50,000 kicks.
budget: 50000
learner: {kind: cmaes}

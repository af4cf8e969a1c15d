# yaml-language-server: $schema=regimen.schema.json
# The stand task's default regimen (stand-kick-noisy-gp.yaml: tracker noise) learned by
# Stable-Baselines3's SAC (issue 34, the deep-RL peers; kickctl/training/rl.py), the learner swapped
# and nothing else (see one-stage-sac.yaml). The budget is the study's 50,000 kicks; the study's
# PyBullet runs take 5,000 of them (--set budget=5000).
extends: stand-kick-noisy-gp.yaml
description: stand-kick with tracker noise (stand-kick-noisy-gp) learned online by Stable-Baselines3's SAC, 50,000 kicks.
budget: 50000
learner: {kind: sb3, algo: sac}

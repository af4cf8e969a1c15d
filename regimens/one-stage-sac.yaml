# yaml-language-server: $schema=regimen.schema.json
# The rolling task's default regimen (one-stage-gp.yaml) learned by Stable-Baselines3's SAC (issue 34,
# the deep-RL peers; kickctl/training/rl.py): one kick a one-step episode, the context (speed, angle
# and the goal point) in, h out, the reward minus the evaluation's error. The learner is swapped and
# nothing else: the stage's conditions, xf and tolerance say where the kicks are aimed and what a
# success is; the agent runs no demonstrations and the goal loops' fields (prowess, walk step, spread
# goals) do not apply. Its hyper-parameters are the RL Zoo's continuous-control defaults
# (kickctl.learning.rl.SB3_DEFAULTS; learning_starts 100). The budget is the study's 50,000 kicks
# (issue 34 item 4, on the analytic backend: --backend analytic); --set budget=N for less.
extends: one-stage-gp.yaml
description: The rolling task in one 4-D stage (one-stage-gp) learned online by Stable-Baselines3's SAC, 50,000 kicks.
budget: 50000
learner: {kind: sb3, algo: sac}

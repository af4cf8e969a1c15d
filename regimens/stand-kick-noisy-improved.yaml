# yaml-language-server: $schema=regimen.schema.json
# stand-kick with tracker noise, improved (docs/results.md says why, with figures):
# * demonstrations that span the goal the way the physics does: the shipped ones
#   all strike at loft 0.55, so the learner sees no loft variation and can only
#   raise the ball with foot speed, which saturates at 8 m/s near z = 0.8 m;
#   these strike low targets with less loft and high ones with more;
# * directed random walk draws centred 0.05 (normalised) ahead toward the goal;
# * prowess 8 instead of 5: the two changes above make goals cheap, and three
#   more first-try successes spread the memory over more of the goal.
# Everything else (tolerance, budget, evaluation) is stand-kick's.
extends: stand-kick-noisy.yaml
description: stand-kick with tracker noise; loft-spanning demonstrations, a directed walk step, prowess 8.
demonstrations:
  - {h: [-0.00012, 0.55, 6.40675, 0.56]}
  - {h: [-0.165, 0.47, 5.7, 0.56]}
  - {h: [0.165, 0.47, 5.7, 0.56]}
  - {h: [-0.165, 0.63, 7.7, 0.56]}
  - {h: [0.165, 0.63, 7.7, 0.56]}
stages:
  0: {walk_step: 0.05, prowess: 8}

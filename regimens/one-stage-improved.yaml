# The rolling task in one 4-D stage (no-decomposition.yaml), improved: the
# stretch row of docs/results.md. On our PyBullet scene one stage learned from
# the backend's five demonstrations already beats the paper's four stages
# (docs/results.md, "The paper's claims"); this makes it better still:
# * directed random walk draws centred 0.05 (normalised) ahead toward the goal;
# * tolerance 0.3 m instead of 0.4 and prowess 10 instead of 5: most goals
#   succeed at the first attempt, so the extra goals are cheap, and they spread
#   the memory over more of the (speed, angle, y, z) space, where the worst
#   kicks are extrapolations into corners no goal visited.
extends: no-decomposition.yaml
description: The rolling task in one 4-D stage, with a walk step, tolerance 0.3 m and prowess 10.
stages:
  0: {tolerance: 0.3, prowess: 10, walk_step: 0.05}

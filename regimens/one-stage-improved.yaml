# yaml-language-server: $schema=regimen.schema.json
# The rolling task in one 4-D stage (no-decomposition.yaml), improved: the
# stretch row of docs/results.md. On our PyBullet scene one stage learned from
# the backend's five demonstrations already beats the paper's four stages
# (docs/results.md, "The paper's claims"); this makes it better still:
# * directed random walk draws centred 0.05 (normalised) ahead toward the goal;
# * tolerance 0.3 m instead of 0.4 and prowess 10 instead of 5: most goals
#   succeed at the first attempt, so the extra goals are cheap, and they spread
#   the memory over more of the (speed, angle, y, z) space, where the worst
#   kicks are extrapolations into corners no goal visited.
# * goals drawn 'spread' (of 8 uniform candidates, the one farthest from every
#   stored experience) and local fits of at least 10 neighbours: prowess is then
#   shown where the memory is thinnest, and a 4-D affine fit is not trusted on
#   the 6-7 points PRESS may pick by chance (those fits were the wild
#   extrapolations behind the worst kicks). Either alone does not help the worst
#   case (docs/results.md, ladder rows); together they halve it.
extends: no-decomposition.yaml
description: The rolling task in one 4-D stage, with a walk step, tolerance 0.3 m, prowess 10, spread goals and fits of at least 10 neighbours.
learner: {kind: lwr, min_neighbors: 10}
stages:
  0: {tolerance: 0.3, prowess: 10, walk_step: 0.05, goal_sampling: spread}

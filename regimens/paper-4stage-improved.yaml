# yaml-language-server: $schema=regimen.schema.json
# paper-4stage, improved for our PyBullet scene (docs/results.md gives the
# measurements behind every change; its "ladder" rows add them one at a time).
# Demonstrations, budgets, prowess and the evaluation are paper-4stage's.
#
# * each stage corrects only the h components that move its outcome: angle
#   [yaw, loft, speed], height [loft, speed], width [yaw]. Duration moves the
#   ball not at all and the nominal timing sits at an extremum of the crossing
#   height, so a stage regressing them learns only the accidental correlations
#   of its perturbation demonstrations, and drifts;
# * height and width stages also see x0 (speed, angle): what stages 1-2 leave
#   uncorrected at extreme incoming conditions (the decomposition's coupling
#   error) is learned instead of averaged over; the paper had to keep its
#   tolerances above that error, and with it learned they can be tighter:
#   0.2 m (height) and 0.3 m (width) instead of 0.3 and 0.4;
# * stages 1-2 aim at one fixed outbound velocity, so their practice targets
#   stay near it (mu 0.005 instead of 0.02 of the velocity ranges, i.e. about
#   0.1 m/s instead of 0.5 m/s, against tolerances of 0.05 and 0.2 m/s);
# * directed random walk draws centred 0.05 (normalised) ahead toward the goal;
# * goals drawn 'spread' (of 8 uniform candidates, the one farthest from every
#   stored experience) and local fits of at least 10 neighbours (PRESS alone
#   picks 6-point neighbourhoods in 3-D inputs by chance and extrapolates wildly).
extends: paper-4stage.yaml
description: paper-4stage with stages that correct only the h components that move their outcome, see x0 in stages 3-4, practise near the fixed velocity in stages 1-2, walk ahead, spread their goals and fit at least 10 neighbours.
learner: {kind: lwr, min_neighbors: 10}
stages:
  0: {walk_step: 0.05, mu: 0.005, goal_sampling: spread}
  1: {h: [yaw, loft, speed], walk_step: 0.05, mu: 0.005, goal_sampling: spread}
  2: {x0: [speed, angle], h: [loft, speed], tolerance: 0.2, walk_step: 0.05, goal_sampling: spread}
  3: {x0: [speed, angle], h: [yaw], tolerance: 0.3, walk_step: 0.05, goal_sampling: spread}

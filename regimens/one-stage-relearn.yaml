# yaml-language-server: $schema=regimen.schema.json
# one-stage-improved.yaml for re-learning on another run's model after the goal moved:
#   kickctl train regimens/one-stage-relearn.yaml --set goal.distance=11 --init-from RUN-AT-9M
# On a prior (--init-from) the first stage learns where to aim the old model (docs/algorithm.md).
# What changes when the goal moves is mostly a function of the goal point, not of the incoming
# ball, whose effect the old model has learned already, so the aiming stage sees the goal point
# (y, z) alone (a 2-D map) and draws its goals uniformly: spread goals would send it first to the
# edges of the mouth, where the old model's kicks are its least sure. Tolerance, prowess and the
# evaluation are one-stage-improved's, so it is judged as learning from scratch is.
# Tried on seed 1000 (3 episodes from a 9 m run): the aim seeing (speed, angle, y, z), or spread
# goals, needed more trials. Without --init-from this would be a 2-D stage for a 4-D task: use
# one-stage-improved.yaml instead.
extends: one-stage-improved.yaml
description: Re-learning the rolling task on another run's model (--init-from) after the goal moved; the first stage aims the old model by the goal point (y, z), goals drawn uniformly.
stages:
  0: {x0: [], goal_sampling: uniform}

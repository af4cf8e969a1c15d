# yaml-language-server: $schema=regimen.schema.json
# The rolling task's default regimen: one-stage-improved.yaml (one 4-D stage,
# the best LWR regimen of docs/results.md) with a Gaussian-process forward model
# (x0, h) -> xf in place of LWR. docs/peers.md ran both on the same 20 seeds
# (root seed 2027, which chose nothing) and picked this learner by its evaluation
# error at every budget from 25 to 400 trials; its options:
# * starts: 4 -- the best of the tuning runs on root seed 1000
#   (docs/peers-tuning.md): the kick for a goal is found in the h box from four
#   starts, the two stored kicks the model predicts nearest the goal for this
#   x0 and two uniform draws (8 by default; 4 scored better);
# * variance_weight: 10.0 -- what is minimised is the predicted squared miss
#   plus 10 times the predictive variance, so the kick stays where the model
#   has data. docs/worst-case.md chose 10 (against 1 and 3) by the mean worst
#   case on root seed 8081 and checked it on 9191 (2026-12-22; rerun with
#   today's code on 2026-12-25 it picks 3, and on 9191 no weight beats 1);
#   docs/peers.md ran 10 beside the tuned 1.0 on its seed 2027, picked it, and
#   checked it on the held-out seed. The stand task's default keeps 1.0 (the schema's default).
# * length_prior: lognormal -- the length scales fitted maximum a posteriori
#   under BoTorch's dimension-scaled log-normal prior instead of by maximum
#   likelihood alone (issue 36);
# * goal_budget: 20 trials per goal instead of 60 (issue 36): with the stage's
#   reach rule (`reach: limits`, the schema's default since issue 36) a goal
#   the h box cannot reach is left once the model is sure of it, and the goals
#   that still ran out of budget were walks stalled short of the goal.
#   Chosen on tuning root seeds 3600-3602 (16 episodes each, PyBullet): before
#   (reach: feasibility, 60 per goal, no prior) 91.5 trials per episode at
#   0.0452 m mean and 0.242 m mean worst error; reach: limits 76.2 trials;
#   with 30 per goal 71.5; with the prior too 67.1; with the prior and 20 per
#   goal 64.0 trials at 0.0450 m and 0.241 m. Checked on held-out root seeds
#   3603 and 3604 (16 episodes each): 89.4 -> 71.7 trials, 0.0477 -> 0.0469 m
#   mean error, 0.233 -> 0.261 m mean worst case (docs/every-kick.md).
# Everything else (walk step, tolerance 0.3 m, prowess 10, spread goals, budget,
# evaluation) is one-stage-improved's. The GP forward
# model with these options is the schema's default learner since issue 19; the
# regimen names it anyway, so that it stays this regimen whatever the default.
extends: one-stage-improved.yaml
description: The rolling task in one 4-D stage (one-stage-improved) with a Gaussian-process forward model instead of LWR.
learner: {kind: gp-forward, starts: 4, variance_weight: 10.0, length_prior: lognormal}
stages:
  0: {goal_budget: 20}

# yaml-language-server: $schema=regimen.schema.json
# The stand task's default regimen (tracker noise): stand-kick-noisy-improved.yaml
# (the best LWR regimen of docs/results.md) with a Gaussian-process forward model
# (x0, h) -> xf in place of LWR. docs/peers.md ran both on the same 20 seeds
# (root seed 2027, which chose nothing) and picked this learner by its evaluation
# error at every budget from 25 to 400 trials; its options are the best of the
# tuning runs on root seed 1000 (docs/peers-tuning.md):
# * starts: 4 -- the kick for a goal is found by L-BFGS-B in the h box from
#   four starts: the two stored kicks the model predicts nearest the goal for
#   this x0, and two uniform draws (8 by default; 4 scored better);
# * variance_weight: 1.0 -- what is minimised is the posterior expectation of
#   the squared miss (predicted miss plus predictive variance), so the kick
#   stays where the model has data;
# * length_prior: lognormal -- the length scales fitted maximum a posteriori
#   under BoTorch's dimension-scaled log-normal prior (issue 36). Tuning root
#   seeds 3600-3602 (16 episodes each, PyBullet): 20.3 -> 18.7 trials per
#   episode at 1.82 -> 1.76 cm mean error; held-out root seeds 3603 and 3604:
#   19.9 -> 17.4 trials at 1.69 -> 1.71 cm (docs/every-kick.md).
# Everything else (demonstrations, walk step, prowess 8, tolerance, budget,
# evaluation) is stand-kick-noisy-improved's. The GP forward
# model with these options is the schema's default learner since issue 19; the
# regimen names it anyway, so that it stays this regimen whatever the default.
extends: stand-kick-noisy-improved.yaml
description: stand-kick with tracker noise (stand-kick-noisy-improved) with a Gaussian-process forward model instead of LWR.
learner: {kind: gp-forward, starts: 4, variance_weight: 1.0, length_prior: lognormal}

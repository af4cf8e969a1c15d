# yaml-language-server: $schema=regimen.schema.json
# Written by kickctl decompose from regimens/stand-kick-noisy-gp.yaml.
# Command: kickctl decompose regimens/stand-kick-noisy-gp.yaml --probes 20 --seed 7000 -o regimens/auto-stand-gp.yaml
# Probes: the first stage's 5 demonstration(s) and 20 probe trial(s) (25 feasible), listed below as the first stage's demonstrations.
# Unit of the coupling numbers: the regimen's tolerance on y, z (0.05).
#
# Span of h the task needs (5th-95th percentile of the inverse fit over 200 random conditions, fraction of each range):
#   yaw 0.66, loft 0.44, speed 0.78, duration 0.10
# Coupling M[o, j]: how far h component j moves outcome o over that span (RMS of the forward fits'
# slopes at 25 feasible trials times the span), in tolerances:
#             yaw       loft       speed   duration
#   y  32.21±0.46  0.15±0.41   0.23±0.62  0.15±0.53
#   z   0.47±0.13  2.68±0.75  11.65±1.00  0.30±0.33
# Singular values of M (independent directions to control, in tolerances): 32.21, 11.95
#   direction 1 (32.21): h yaw -1.00, loft -0.01, speed -0.01, duration -0.00; outcomes y -1.00, z -0.02
#   direction 2 (11.95): h yaw -0.02, loft +0.22, speed +0.97, duration +0.02; outcomes y -0.02, z +1.00
# (± a standard error from 20 random halves of the trials.) An h component is corrected when some entry is >= 0.5 by 2 standard
# errors; an entry that cannot be shown below 0.5 (entry + 2 s.e.) couples its outcome to it; connected groups are the stages; x0 is seen likewise.
# Corrected by no stage (no effect of 0.5 tolerance shown): duration (held at the backend's nominal kick).
# Result: ONE stage. Every outcome is coupled to the others through an h component, so a split could leave a coupling error of half a tolerance or more unseen; fewer, wider stages it is.
# Forward fits' leave-one-out RMS error: y 0.019, z 0.019
# Practice settings (strategy, prowess, eta, mu, walk step, goal sampling, budgets) are the source's last stage's.
task: stand
backend: pybullet
backend_options: {tracker_noise: true}
description: 'Stages found by kickctl decompose from regimens/stand-kick-noisy-gp.yaml: y+z by yaw, loft,
  speed.'
seed: 0
budget: 300
learner: {n_restarts_optimizer: 1, refit_start: 8, refit_growth: 1.25, outputs: separate, kind: gp-forward,
  starts: 4, data_starts: null, variance_weight: 1.0}
stages:
  # stage 1: outcomes y, z; leading singular value 32.21; the other stages' h (none) move them by 0 (tolerance 0.05 = max(0.05, 2 x that)); sees x0 none
  - name: y-z
    x0: []
    xf: [y, z]
    h: [yaw, loft, speed]
    conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}
    tolerance: 0.05
    prowess: 8
    repeats: 1
    eta: 0.02
    mu: 0.02
    strategy: directed-random
    goal_sampling: uniform
    walk_step: 0.05
    goal_budget: 60
    stage_budget: 1000
    demonstrations:
      - {x0: [], h: [-0.00012, 0.55, 6.40675, 0.56]}  # demonstration 1: y 0.042, z 0.514
      - {x0: [], h: [-0.165, 0.47, 5.7, 0.56]}  # demonstration 2: y -0.503, z 0.230
      - {x0: [], h: [0.165, 0.47, 5.7, 0.56]}  # demonstration 3: y 0.491, z 0.241
      - {x0: [], h: [-0.165, 0.63, 7.7, 0.56]}  # demonstration 4: y -0.505, z 0.836
      - {x0: [], h: [0.165, 0.63, 7.7, 0.56]}  # demonstration 5: y 0.506, z 0.827
      - {x0: [], h: [-0.23346645988356587, 0.633952449939494, 7.678459114985347, 0.5638042175369856]}  # probe 1: y -0.706, z 0.839
      - {x0: [], h: [0.2707229042729856, 0.6260132959973869, 7.695021961048842, 0.5538020852882658]}  # probe 2: y 0.832, z 0.831
      - {x0: [], h: [0.07354480965120008, 0.6107519699093155, 7.818228133943962, 0.556412074298335]}  # probe 3: y 0.222, z 0.844
      - {x0: [], h: [-0.07328708402950507, 0.5373584794868206, 6.6723133918728195, 0.561512885613331]}  # probe 4: y -0.223, z 0.548
      - {x0: [], h: [0.07086995089725827, 0.5150836023377862, 6.2014595663807235, 0.5609968893904947]}  # probe 5: y 0.208, z 0.417
      - {x0: [], h: [-0.1286489375541219, 0.4759021465286053, 5.4036047294076885, 0.5652881023676937]}  # probe 6: y -0.405, z 0.149
      - {x0: [], h: [0.028781492335313585, 0.4753309259842337, 5.329614196577979, 0.5664732743876038]}  # probe 7: y 0.076, z 0.111
      - {x0: [], h: [0.17945038820838294, 0.5747892170537149, 6.896918917842206, 0.5592976810136698]}  # probe 8: y 0.547, z 0.623
      - {x0: [], h: [-0.3302563578975033, 0.5660416007840162, 6.919701792668291, 0.5653030418676646]}  # probe 9: y -1.024, z 0.619
      - {x0: [], h: [0.1712917927321915, 0.603005335279555, 6.803309162712847, 0.5540377376270582]}  # probe 10: y 0.510, z 0.645
      - {x0: [], h: [-0.18309798816109413, 0.5836261119627624, 7.358882808006073, 0.5592050828761012]}  # probe 11: y -0.556, z 0.730
      - {x0: [], h: [-0.07989380936505094, 0.5050746067531583, 5.884786104584706, 0.5637165012525095]}  # probe 12: y -0.238, z 0.315
      - {x0: [], h: [-0.18849948980978154, 0.46571883527241653, 5.274236087617228, 0.5543782923266246]}  # probe 13: y -0.581, z 0.067
      - {x0: [], h: [-0.06757341948143131, 0.47638586736611493, 6.509554138924847, 0.5611185737990698]}  # probe 14: y -0.206, z 0.463
      - {x0: [], h: [-0.036632110213052, 0.511881749401789, 6.642581292726997, 0.5636141405979794]}  # probe 15: y -0.105, z 0.523
      - {x0: [], h: [-0.07733211147651836, 0.6479232391878016, 7.945419256185883, 0.5581985043003286]}  # probe 16: y -0.232, z 0.899
      - {x0: [], h: [0.32114121100885357, 0.6079350920496568, 7.426189725082242, 0.5639249708235938]}  # probe 17: y 0.997, z 0.756
      - {x0: [], h: [0.03147702497727977, 0.5381840112157904, 5.95797263160298, 0.5637240052231348]}  # probe 18: y 0.090, z 0.367
      - {x0: [], h: [0.19963172157069226, 0.5184443219960995, 6.320556664454115, 0.5587976767474931]}  # probe 19: y 0.608, z 0.444
      - {x0: [], h: [0.19611101954667248, 0.49710633787471836, 5.829260184212137, 0.5629302908652453]}  # probe 20: y 0.578, z 0.300
evaluation:
  conditions: 30
  mode: random
  points: []
  margin: 0.1
  seed: 12345
  tolerance: 0.1

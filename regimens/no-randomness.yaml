# yaml-language-server: $schema=regimen.schema.json
# Ablation: no randomness in the practice points (eta = mu = 0 in every stage).
# `stages` is a list: a mapping keyed by stage index merges into those stages of
# the parent, so only eta and mu change.
extends: paper-4stage.yaml
description: Ablation of paper-4stage, directed random learning with eta = mu = 0.
stages:
  0: {eta: 0.0, mu: 0.0}
  1: {eta: 0.0, mu: 0.0}
  2: {eta: 0.0, mu: 0.0}
  3: {eta: 0.0, mu: 0.0}

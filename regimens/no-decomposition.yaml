# yaml-language-server: $schema=regimen.schema.json
# Ablation: no staged transfer. The whole rolling task (speed and angle in,
# goal-plane point out) is learned in one 4-D stage.
# `extends:` merges mappings recursively; `stages` is a list, so it is replaced whole.
extends: paper-4stage.yaml
description: Ablation of paper-4stage, one 4-D stage instead of four.
stages:
  - name: all
    x0: [speed, angle]
    xf: [y, z]
    conditions:
      speed: range
      angle: range
      y: [-3.4, 3.4]
      z: [0.1, 2.3]
    tolerance: 0.4
    prowess: 5
    strategy: directed-random
    demonstrations: {source: backend}

# yaml-language-server: $schema=regimen.schema.json
# Ablation: every stage learns by zero-beat (aim at the goal, no practice points).
# `stages` is a list: a mapping keyed by stage index merges into those stages of
# the parent, so only `strategy` changes.
extends: paper-4stage.yaml
description: Ablation of paper-4stage, zero-beat learning in every stage.
stages:
  0: {strategy: zero-beat}
  1: {strategy: zero-beat}
  2: {strategy: zero-beat}
  3: {strategy: zero-beat}

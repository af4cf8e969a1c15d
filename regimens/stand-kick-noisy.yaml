# yaml-language-server: $schema=regimen.schema.json
# stand-kick as shipped, with the PyBullet backend's emulated motion tracker:
# the flight is reported with tracker jitter and occasional marker
# misidentification (kickctl/backends/pybullet/), as the paper's hardware saw it.
extends: stand-kick.yaml
description: Ball on a stand kicked to any point of a 2 m x 1 m goal at 3 m, one stage, tracker noise on.
backend_options: {tracker_noise: true}

extends: bad-parent.yaml
budget: 200

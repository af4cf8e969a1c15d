extends: bad-extends-cycle.yaml
budget: 200

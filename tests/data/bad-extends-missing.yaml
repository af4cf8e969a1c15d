# extends a file that is not there
extends: no-such-parent.yaml
budget: 100

"""``python -m kickctl.cli``: the ``kickctl`` script."""

from kickctl.cli import main

main()

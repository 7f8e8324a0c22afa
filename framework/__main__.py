"""``python -m covplan``: the same command line as the ``covplan`` script."""

from covplan.cli import main

main()

"""``python -m rlcore``: the command line."""

from rlcore.cli import main

main()

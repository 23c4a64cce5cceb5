"""``python -m mecanum``: the command-line tool (same as the ``mecanum`` command)."""

from mecanum.cli.app import main

main()

"""``python -m mecanum``: the command-line tool (same as the ``mecanum`` command)."""

from .cli import main

main()

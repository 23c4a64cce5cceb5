"""The ``mecanum`` command line: :mod:`~mecanum.cli.app` (the typer app and the single-robot
commands), :mod:`~mecanum.cli.common` (what every command shares), and one module per family of
commands (:mod:`~mecanum.cli.fleet`, :mod:`~mecanum.cli.sweep`, :mod:`~mecanum.cli.ros2`).
"""

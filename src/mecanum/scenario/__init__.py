"""Scenarios: the frozen :class:`~mecanum.scenario.spec.Scenario` and its checks, the problems and
ranges every check shares (:mod:`~mecanum.scenario.problems`), the file schema
(:mod:`~mecanum.scenario.schema`, pydantic) and the files (:mod:`~mecanum.scenario.files`: built-ins,
load, dump). Importing this package loads no submodule.
"""

"""The reconfiguration block: the policies that stop and re-plan a reference
(:mod:`~mecanum.reconfig.policies`) and the supervisor that applies them to the way ahead
(:mod:`~mecanum.reconfig.supervisor`, a :class:`~mecanum.reconfig.supervisor.Lookout`).
"""

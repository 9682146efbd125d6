"""The onboard replanning daemon's parts (no pymavlink here: the link layer speaks our types).

- :mod:`.threat_store` — ``ThreatStore``: THREAT_REPORTs validated, the picture and its id.
- :mod:`.problem` — ``problem_for``: configuration + picture + vehicle state -> problem.
- :mod:`.planner_worker` — ``PlannerWorker``: planning off the loop in a thread; ``judge``
  drops stale, old, approximate and failed outcomes.
- :mod:`.planner_process` — ``ProcessPlannerWorker``: the same, in a child process (the
  daemon's default), replaced when it dies or hangs.
- :mod:`.decision` — ``should_upload`` / ``assess``: when a route replaces the flown mission.
- :mod:`.status` — ``StatusReporter``: rate-limited STATUSTEXT.

The configuration is :mod:`stealth_onboard.daemon.config` (docs/configuration.md).
"""

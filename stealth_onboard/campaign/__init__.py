"""``stealth-onboard campaign``: every planner on many layouts, on one machine or a Ray cluster.

- :mod:`.tasks`: what one task is (layout, algorithm, situation, seed, work budget), its key,
  and :func:`~.tasks.run_task`, which flies it and returns one flat row (pure apart from
  reading the layout text it is given);
- :mod:`.store`: the Parquet results folder, written as rows come, read back for resume;
- :mod:`.runner`: Ray orchestration (a local instance or ``--address``), retries, progress;
- :mod:`.summary`: per algorithm x situation x family figures, the gap to the reference;
- :mod:`.report`: PNG figures;
- :mod:`.cli`: the command line.

Docs: docs/campaigns.md (determinism rule, columns, clusters).
"""

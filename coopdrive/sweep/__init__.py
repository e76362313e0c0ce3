"""Sweeps: RSU communication policies evaluated over byte budgets and degraded conditions.

- :mod:`.cells` - what a cell is (scenario, ego, RSU policy, condition) and the
  scenario overrides each budget or robustness level becomes;
- :mod:`.store` - the per-episode records in Parquet, kept across runs;
- :mod:`.runner` - running the missing episodes on common random numbers, in workers;
- :mod:`.analysis` - per-cell summaries, paired comparisons, the Pareto front;
- :mod:`.open_loop` - the robustness levels replayed open loop on a log;
- :mod:`.report` - report.md, CSV and PNG figures;
- :mod:`.cli` - ``coopdrive sweep budgets`` and ``coopdrive sweep robustness``.
"""

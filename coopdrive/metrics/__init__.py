"""Metrics: how well a drive, an episode or a detector went, one function per metric.

- :mod:`.rewards` - the environment's per-step reward terms (progress, collision,
  at-fault, off-road, comfort, TTC) and their weights;
- :mod:`.outcome` - an ego's episode outcome (when it leaves, at-fault crashes, route
  completion), shared by the environment, closed-loop evaluation and the expert's
  bare-world runner;
- :mod:`.delivery` - what V2X delivered to an ego in time: hidden road users coming
  onto its path, and the age of that information;
- :mod:`.detection` - the RSU detector's average precision.

The package sits below the environment (the env computes its rewards with it): it reads
snapshots, statuses and sensor outputs, never an env, a policy or a log.
"""

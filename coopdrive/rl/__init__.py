"""Reinforcement learning with TorchRL: ``coopdrive rl`` (:mod:`.cli`, the loop in :mod:`.ppo`).

- :mod:`.actor` - the imitation-trained flow planner as a stochastic policy
  (ReinFlow): a learned, bounded noise scale per Euler step, the whole chain as the
  action, its exact log-probability re-scored teacher-forced, wrapped as a TorchRL
  ``ProbabilisticActor``; the KL anchor to the imitation planner; the critic, a value
  head on the pooled context;
- :mod:`.dsrl` - the DSRL baseline: a Gaussian policy over the frozen planner's initial
  noise;
- :mod:`.ego` - the ego's agent (actor, rollout policy, critic, loss, optimiser) for
  either method; :mod:`.rsu` - the RSU's, a per-track scorer learning what to send;
- :mod:`.env` - the vector env the ego learns in, as a TorchRL env;
- :mod:`.config` - the RL presets (``agents/*.toml`` with ``role = "rl"``);
- :mod:`.curves` - ``curves.png`` from a run's metrics.
"""

"""Reinforcement learning on the OmniV2X planner with TorchRL.

- :mod:`.actor` - the imitation-trained flow planner as a stochastic policy
  (ReinFlow): a learned, bounded noise scale per Euler step, the whole chain as the
  action, its exact log-probability re-scored teacher-forced, wrapped as a TorchRL
  ``ProbabilisticActor``; and the critic, a value head on the pooled context;
- :mod:`.dsrl` - the DSRL baseline: a Gaussian policy over the frozen planner's initial
  noise.
"""

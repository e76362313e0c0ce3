"""Policies for the gym's agents, registered by name and built from agent presets.

Importing this package registers every built-in policy (see :mod:`.registry`).
:class:`.team.PolicyTeam` drives every agent of an env with presets;
:class:`.single_ego.SingleEgoEnv` is the single-ego Gymnasium view whose other agents
follow presets, and :class:`.single_ego_vector.SingleEgoVectorEnv` N of those in
lock-step (:mod:`.lockstep` steps them, in this process or in workers). Policies sit
above the environment: the env never imports them.
"""

from coopdrive.policies import ego, expert, learned_rsu, omniv2x_ego, rsu  # noqa: F401  (registers the built-in policies)
from coopdrive.policies.registry import POLICIES, load_agent_spec, make_agent, policy_names, register

__all__ = ["POLICIES", "load_agent_spec", "make_agent", "policy_names", "register"]

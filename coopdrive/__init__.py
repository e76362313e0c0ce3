"""coopdrive: a multi-agent V2X cooperative-driving gym with a PettingZoo interface.

    import coopdrive
    env = coopdrive.parallel_env("intersection-occluded")   # PettingZoo ParallelEnv
    aec = coopdrive.env("intersection-occluded")            # the same as an AEC env
    gym = coopdrive.gym_env("intersection-occluded", rsu="risk")  # single-ego Gymnasium
    vec = coopdrive.vector_env("intersection-occluded", num_envs=8, seed=0)  # 8 of those, lock-step

The parts, in data-flow order (see README.md): ``coopdrive.sim`` (the world on
highway-env), ``coopdrive.sensors`` and ``coopdrive.tracking`` (RSU perception, the
ego's camera and GNSS), ``coopdrive.v2x`` (SDSM/BSM/MAP codec and the channel),
``coopdrive.metrics`` (rewards, episode outcome, detector AP), ``coopdrive.environment``
(the agents' env), ``coopdrive.policies``, ``coopdrive.data`` (driving logs) and
``coopdrive.config`` (presets). The layers are import-linter contracts in pyproject.toml. The planner is the package ``omniv2x``.
The environment constructors import lazily so ``import coopdrive`` stays cheap.
"""

from coopdrive.version import __version__  # noqa: F401  (the package's public version)

GYM_ID = "coopdrive/SingleEgo-v0"


def parallel_env(scenario: str = "intersection-occluded", **kwargs):
    """The multi-agent env (``pettingzoo.ParallelEnv``); kwargs as in
    :class:`coopdrive.environment.parallel.CoopDriveEnv`."""
    from coopdrive.environment.parallel import CoopDriveEnv

    return CoopDriveEnv(scenario, **kwargs)


def env(scenario: str = "intersection-occluded", **kwargs):
    """The multi-agent env as a PettingZoo AEC env (through ``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, **kwargs))


def gym_env(scenario: str = "intersection-occluded", rsu: str = "risk", **kwargs):
    """The single-ego Gymnasium env: ego_0 learns, RSUs follow the ``rsu`` policy preset."""
    from coopdrive.policies.single_ego import SingleEgoEnv

    return SingleEgoEnv(scenario, rsu, **kwargs)


def vector_env(scenario: str = "intersection-occluded", num_envs: int = 1, *, seed: int | None = None,
               workers: int = 1, rsu: str = "risk", **kwargs):
    """``num_envs`` single-ego worlds in lock-step as one ``gymnasium.vector.VectorEnv``
    (same-step auto-reset; world i's first episode seed ``seed + i``), split over
    ``workers`` processes; kwargs as in
    :class:`coopdrive.policies.single_ego_vector.SingleEgoVectorEnv`."""
    from coopdrive.policies.single_ego_vector import SingleEgoVectorEnv

    return SingleEgoVectorEnv(scenario, num_envs, seed=seed, workers=workers, rsu=rsu, **kwargs)


def _register_with_gymnasium() -> None:
    """``gymnasium.make("coopdrive/SingleEgo-v0", scenario=..., rsu=...)`` works after
    ``import coopdrive``; registration is cheap (an entry point string)."""
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency; tolerate odd installs
        return
    if GYM_ID not in gymnasium.registry:
        gymnasium.register(id=GYM_ID, entry_point="coopdrive.policies.single_ego:SingleEgoEnv")


_register_with_gymnasium()

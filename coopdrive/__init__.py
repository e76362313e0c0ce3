"""coopdrive: a multi-agent V2X cooperative-driving gym with a PettingZoo interface.

The parts, in data-flow order (see README.md): ``coopdrive.sim`` (the world on
highway-env), ``coopdrive.sensors`` and ``coopdrive.tracking`` (RSU perception, the
ego's camera and GNSS), ``coopdrive.v2x`` (SDSM/BSM/MAP codec and the channel), and
``coopdrive.config`` (presets). The planner is the separate package ``omniv2x``.
"""

__version__ = "0.1.0"

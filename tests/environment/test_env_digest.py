"""Same seed, same episode: a recorded digest per scenario preset.

Each digest hashes 12 policy steps of seed 3 (expert egos, risk-ranked RSUs): the
actions, every observation, reward, termination and info, and the world's positions,
velocities and headings. Values are hashed as float64, so a dtype change (an int8 mask
becoming bool) keeps the digest; any change of a number changes it. A refactor must
leave every digest as it is; a deliberate behaviour change re-records them with
``python tests/environment/test_env_digest.py --record``.

numpy's transcendental functions give results that differ in the last bits between CPU
families (its AVX-512 kernels are not its AVX2 ones), and an episode amplifies those bits.
So the digests are recorded per float-math fingerprint (a hash of numpy's sin, cos, exp, tanh,
arctan2 and hypot on fixed inputs): ``--record`` writes this machine's entry and
keeps the others. On a machine whose fingerprint has no entry the comparison is skipped
and says so; record one there to check it.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from coopdrive.config import preset_names
from coopdrive.policies.team import PolicyTeam
from coopdrive.environment.parallel import CoopDriveEnv

RECORDED = Path(__file__).parent / "data" / "episode_digests.json"
STEPS, SEED = 12, 3


def float_fingerprint() -> str:
    """What makes numpy's float math differ between machines, hashed."""
    x = np.random.default_rng(0).uniform(-20.0, 20.0, 4096)
    h = hashlib.sha256()
    for f in (np.sin, np.cos, np.exp, np.tanh):  # the kernels numpy dispatches per CPU
        h.update(f(x).tobytes())
    h.update(np.arctan2(x[:-1], x[1:]).tobytes())
    h.update(np.hypot(x[:-1], x[1:]).tobytes())
    return h.hexdigest()[:16]


def recorded() -> dict[str, str]:
    """This machine's recorded digests (skips the test where none were recorded)."""
    fp = float_fingerprint()
    by_machine = json.loads(RECORDED.read_text())
    if fp not in by_machine:
        pytest.skip(f"no episode digests recorded for this machine's float math (fingerprint {fp}; recorded: "
                    f"{', '.join(sorted(by_machine))}); record them with --record")
    return by_machine[fp]


def _feed(h, value) -> None:
    if isinstance(value, dict):
        for key in sorted(value):
            h.update(str(key).encode())
            _feed(h, value[key])
    elif isinstance(value, (list, tuple)):
        for item in value:
            _feed(h, item)
    elif isinstance(value, (bytes, bytearray)):
        h.update(bytes(value))
    elif isinstance(value, str):
        h.update(value.encode())
    else:
        array = np.asarray(value)
        if array.dtype.kind in "biuf":
            h.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        else:
            h.update(repr(value).encode())


def episode_digest(scenario: str) -> str:
    env = CoopDriveEnv(scenario)
    team = PolicyTeam(env, "expert", "rsu-risk")
    obs, _ = team.reset(SEED)
    h = hashlib.sha256()
    for _ in range(STEPS):
        if not env.agents:
            break
        actions = team.actions(obs)
        _feed(h, actions)
        obs, rewards, terminations, truncations, infos = env.step(actions)
        _feed(h, obs)
        _feed(h, [rewards, terminations, truncations])
        _feed(h, {a: {k: v for k, v in info.items() if not isinstance(v, str)} for a, info in infos.items()})
        snap = env.snapshot
        _feed(h, [snap.position, snap.velocity, snap.heading])
    return h.hexdigest()


@pytest.mark.parametrize("scenario", preset_names("envs"))
def test_episode_digest_matches_recording(scenario):
    assert episode_digest(scenario) == recorded()[scenario]


def test_every_machine_entry_has_every_preset():
    by_machine = json.loads(RECORDED.read_text())
    assert by_machine and all(sorted(d) == sorted(preset_names("envs")) for d in by_machine.values())


if __name__ == "__main__":
    if "--record" not in sys.argv:
        sys.exit("usage: python tests/environment/test_env_digest.py --record")
    by_machine = json.loads(RECORDED.read_text()) if RECORDED.exists() else {}
    by_machine[float_fingerprint()] = {name: episode_digest(name) for name in preset_names("envs")}
    RECORDED.write_text(json.dumps(by_machine, indent=1, sort_keys=True) + "\n")

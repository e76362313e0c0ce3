"""Same seed, same episode: a recorded digest per scenario preset.

Each digest hashes 12 policy steps of seed 3 (expert egos, risk-ranked RSUs): the
actions, every observation, reward, termination and info, and the world's positions,
velocities and headings. Values are hashed as float64, so a dtype change (an int8 mask
becoming bool) keeps the digest; any change of a number changes it. A refactor must
leave every digest as it is; a deliberate behaviour change re-records them with
``python tests/environment/test_env_digest.py --record``.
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


@pytest.mark.parametrize("scenario", sorted(json.loads(RECORDED.read_text())))
def test_episode_digest_matches_recording(scenario):
    assert episode_digest(scenario) == json.loads(RECORDED.read_text())[scenario]


def test_every_preset_has_a_recorded_digest():
    assert sorted(json.loads(RECORDED.read_text())) == sorted(preset_names("envs"))


if __name__ == "__main__":
    if "--record" not in sys.argv:
        sys.exit("usage: python tests/environment/test_env_digest.py --record")
    RECORDED.write_text(json.dumps({name: episode_digest(name) for name in preset_names("envs")}, indent=1) + "\n")

"""Closed-loop evaluation: ego and RSU policies driving seeded episodes of a scenario.

:func:`evaluate` runs ``episodes`` episodes with seeds ``seed, seed + 1, ...`` (the
same call gives the same numbers, bit for bit) and returns a summary dict with the
per-episode records. Conventions, named in every summary (``conventions``):

- unit: the episode. In a multi-ego scenario an episode counts as a collision (at
  fault, off-road, arrived) if any of its egos did, and continuous metrics are the mean
  over its egos;
- route completion: the share of the route from the ego's start to its arrival point
  (``ARRIVED_MARGIN_M`` before the route's end) that it drove, clipped to [0, 1], 1 once
  arrived (:mod:`coopdrive.metrics.outcome`, the expert's bare-world runner uses it too);
- progress: metres along the route driven in the episode;
- comfort: the mean over steps of the environment's |jerk| [m/s^3] and |lateral
  acceleration| [m/s^2] terms, and the share of steps over the NAVSIM comfort bounds
  (|jerk| 8.37 m/s^3, |a_lat| 4.89 m/s^2);
- min TTC: the smallest constant-velocity time to collision [s] (coopdrive.metrics.rewards),
  capped at its 5 s horizon;
- bytes/s: SDSM + MAP bytes each RSU put on the air per second of episode (UPER,
  MessageFrame included, no security envelope), the same messages in JSON (X.697
  JER), and the bytes each ego received per second;
- delivered in time: of the road users that came onto an ego's path (within 3 m of its
  route, at most 30 m ahead) while hidden from its camera, the share its V2X inbox held
  1 to 5 s before, and the age of that information (:mod:`coopdrive.metrics.delivery`);
  pooled over egos and episodes (delivered / hidden), with an episode bootstrap interval;
- intervals: 95 %; the Wilson score interval for rates (shares of episodes), a seeded
  percentile bootstrap for means. Both stay inside the metric's range (a rate in
  [0, 1]; a bootstrap mean between the smallest and largest episode value, so route
  completion stays in [0, 1] and TTC >= 0), which a Student-t interval does not.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from coopdrive.conventions import STEP_DT_S
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.eval_delivery import DeliveryProbe
from coopdrive.metrics.outcome import FLAGS, EgoOutcome
from coopdrive.metrics.rewards import TTC_HORIZON_S
from coopdrive.policies.team import PolicyTeam
from coopdrive.sim.ego import ARRIVED_MARGIN_M
from coopdrive.stats import BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, CONFIDENCE, bootstrap_interval, ratio_interval, wilson

JERK_LIMIT = 8.37  # [m/s^3] NAVSIM comfort bound on |jerk|
LAT_ACCEL_LIMIT = 4.89  # [m/s^2] NAVSIM comfort bound on |lateral acceleration|
RATES = FLAGS  # the share of episodes with each outcome flag
MEANS = ("route_completion", "progress_m", "time_s", "mean_speed_mps", "jerk", "lateral_accel",
         "comfort_violation", "min_ttc_s", "hidden_share")
# what reached the egos (coopdrive.metrics.delivery): counts, summed over an episode's egos
DELIVERY_COUNTS = ("conflicts", "hidden_conflicts", "hidden_delivered", "info_age_sum_s")
CONVENTIONS = {
    "unit": "episode (multi-ego: any ego for rates, mean over egos otherwise)",
    "route_completion": f"(s_end - s_start) / (route_length - {ARRIVED_MARGIN_M:g} m - s_start), clipped to [0, 1]; 1 once arrived",
    "comfort": f"mean |jerk| m/s^3 and |a_lat| m/s^2 per step; violation = share of steps over {JERK_LIMIT} / {LAT_ACCEL_LIMIT}",
    "min_ttc_s": f"constant-velocity TTC, capped at {TTC_HORIZON_S:g} s",
    "bytes_per_s": "SDSM + MAP UPER bytes on the air per RSU per second, MessageFrame included, no security envelope",
    "json_bytes_per_s": "the same messages in JSON (X.697 JER, compact), per RSU per second",
    "received_bytes_per_s": "UPER bytes delivered to each ego per second of its episode",
    "delivered_share": "road users coming onto the ego's path (<= 3 m from its route, <= 30 m ahead) unseen by its "
                       "camera 1-5 s before, that its inbox held then; pooled: sum delivered / sum hidden",
    "info_age_s": "age of a delivered user's newest object at the last of those steps the inbox held it",
    "interval": f"95 %: Wilson score for rates, percentile bootstrap for means "
                f"({BOOTSTRAP_RESAMPLES} resamples, seed {BOOTSTRAP_SEED}); both stay inside the metric's range",
}


def summarize(records: list[dict], rsu_names: Sequence[str], means: Sequence[str] = MEANS) -> dict:
    """Rates (with Wilson intervals) and ``means`` (with bootstrap intervals) over episode records."""
    n = len(records)
    out: dict = {"episodes": n}
    for key in RATES:
        k = int(sum(bool(r[key]) for r in records))
        lo, hi = wilson(k, n)
        out[key] = {"rate": k / n if n else math.nan, "count": k, "low": lo, "high": hi}
    for key in means:
        m, lo, hi = bootstrap_interval([r[key] for r in records])
        out[key] = {"mean": m, "low": lo, "high": hi}
    for column in ("bytes_per_s", "json_bytes_per_s"):  # per RSU (none in the expert's bare world)
        out[column] = {}
        for name in rsu_names:
            m, lo, hi = bootstrap_interval([r[column][name] for r in records])
            out[column][name] = {"mean": m, "low": lo, "high": hi}
    if records and "hidden_conflicts" in records[0]:  # (the bare world has no radio to deliver with)
        m, lo, hi = bootstrap_interval([r["received_bytes_per_s"] for r in records])
        out["received_bytes_per_s"] = {"mean": m, "low": lo, "high": hi}
        for key, num, den in (("delivered_share", "hidden_delivered", "hidden_conflicts"),
                              ("info_age_s", "info_age_sum_s", "hidden_delivered")):
            m, lo, hi = ratio_interval([r[num] for r in records], [r[den] for r in records])
            out[key] = {"mean": m, "low": lo, "high": hi, "of": int(sum(r[den] for r in records))}
    out["interval"] = {"confidence": CONFIDENCE, "rates": "wilson", "means": "bootstrap-percentile",
                       "resamples": BOOTSTRAP_RESAMPLES, "seed": BOOTSTRAP_SEED}
    return out


def _terms(info: dict) -> dict:
    """The reward terms of an ego's info (its ``term_*`` keys), by term name."""
    return {k[len("term_"):]: v for k, v in info.items() if k.startswith("term_")}


class _EgoTally:
    """Per-ego accumulators of one episode."""

    def __init__(self, start_m: float, length_m: float):
        self.outcome = EgoOutcome(start_m, length_m)
        self.steps = 0
        self.jerk = self.lat = self.violations = 0.0
        self.min_ttc = TTC_HORIZON_S
        self.hidden = self.near_steps = 0
        self.received = 0  # [B] V2X bytes delivered to the ego

    def update(self, info: dict, ttc: float) -> None:
        t = _terms(info)
        self.steps += 1
        self.outcome.update(info["crashed"], t["at_fault"] > 0, info["off_road"], info["arrived"], info["progress_m"])
        self.jerk += t["jerk"]
        self.lat += t["lateral_accel"]
        self.violations += float(t["jerk"] > JERK_LIMIT or t["lateral_accel"] > LAT_ACCEL_LIMIT)
        self.min_ttc = min(self.min_ttc, ttc)
        self.hidden += int(info["hidden"] > 0)
        self.received += int(info["bytes_received"])

    def record(self) -> dict:
        outcome = self.outcome.record()
        time_s = self.steps * STEP_DT_S
        steps = max(self.steps, 1)
        return {**outcome, "time_s": time_s,
                "mean_speed_mps": outcome["progress_m"] / max(time_s, STEP_DT_S), "jerk": self.jerk / steps,
                "lateral_accel": self.lat / steps, "comfort_violation": self.violations / steps,
                "min_ttc_s": self.min_ttc, "hidden_share": self.hidden / steps,
                "received_bytes_per_s": self.received / max(time_s, STEP_DT_S)}


def frame_of(env: CoopDriveEnv, obs: dict) -> np.ndarray:
    """(H, W, 3) uint8 GIF frame: the top-down view (camera-visible users, RSU tracks,
    delivered messages) over the first ego's current camera image, scaled to its width."""
    top = env.render()
    cam = obs.get(env.ego_names[0], {}).get("camera") if obs else None
    if cam is None:
        return top
    img = np.transpose(cam[-1], (1, 2, 0))  # (H, W, 3) the frame at t
    scale = max(1, top.shape[1] // img.shape[1])
    img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    strip = np.zeros((img.shape[0], top.shape[1], 3), np.uint8)
    strip[:, : min(img.shape[1], top.shape[1])] = img[:, : top.shape[1]]
    return np.concatenate([top, strip], axis=0)


def write_gif(path: str, frames: list[np.ndarray]) -> None:
    """Write the frames as a GIF at the policy rate (2 frames per second), looping."""
    import imageio.v2 as imageio

    imageio.mimsave(path, frames, duration=STEP_DT_S * 1000, loop=0)


def run_episode(team: PolicyTeam, seed: int, on_step: Callable[[CoopDriveEnv, dict], None] | None = None,
                max_steps: int | None = None) -> dict:
    """One closed-loop episode of ``team``'s env; its record (flags, metrics, bytes, per-ego records)."""
    env = team.env
    obs, infos = team.reset(seed)
    tally = {a: _EgoTally(infos[a]["progress_m"], infos[a]["route_length_m"]) for a in env.ego_names}
    probe = DeliveryProbe(env)
    probe.after_reset()
    sent = dict.fromkeys(env.rsu_names, 0)
    steps = 0
    if on_step is not None:
        on_step(env, obs)
    while env.agents and (max_steps is None or steps < max_steps):
        obs, _, _, _, infos = env.step(team.actions(obs))
        steps += 1
        for a, info in infos.items():
            if a in tally:
                tally[a].update(info, info["ttc_s"])
            elif a in sent:
                sent[a] += int(info["bytes_sent"])
        probe.after_step([a for a in infos if a in tally])
        if on_step is not None:
            on_step(env, obs)
    per_ego = {a: {**t.record(), **probe.ego_record(a)} for a, t in tally.items()}
    rec: dict = {"seed": int(seed), "steps": steps}
    for key in RATES:
        rec[key] = any(r[key] for r in per_ego.values())
    for key in MEANS + ("received_bytes_per_s",):
        rec[key] = float(np.mean([r[key] for r in per_ego.values()]))
    for key in DELIVERY_COUNTS:
        rec[key] = sum(r[key] for r in per_ego.values())
    duration = max(steps, 1) * STEP_DT_S
    rec["bytes_per_s"] = {n: sent[n] / duration for n in env.rsu_names}
    rec["json_bytes_per_s"] = {n: b / duration for n, b in probe.json_bytes_sent().items()}
    rec["egos"] = per_ego
    return rec


def evaluate(scenario: str, ego: str, rsu: str, episodes: int, seed: int = 0, *,
             overrides: Sequence[str] = (), ego_overrides: Sequence[str] = (), rsu_overrides: Sequence[str] = (),
             render: str | None = None, render_episode: int = 0, progress: bool = True,
             max_steps: int | None = None) -> dict:
    """Run ``episodes`` seeded episodes; the summary dict with ``records`` (one per episode).

    ``ego`` and ``rsu`` are agent presets (names or paths) used for every ego and every
    RSU; ``overrides`` are scenario ``--set`` strings. With ``render`` (a .gif path) the
    episode ``render_episode`` is drawn (top-down view: the ego's camera-visible users,
    the RSU's tracks and the messages that reached the ego; the ego's camera below).
    """
    if episodes < 1:
        raise ValueError(f"episodes={episodes}; expected >= 1")
    env = CoopDriveEnv(scenario, overrides=tuple(overrides), render_mode="rgb_array" if render else None)
    team = PolicyTeam(env, ego, rsu, tuple(ego_overrides), tuple(rsu_overrides))
    seeds = [seed + k for k in range(episodes)]
    records = []
    iterator = seeds
    if progress:
        from tqdm import tqdm

        iterator = tqdm(seeds, desc=f"{scenario} {ego}/{rsu}", unit="ep", leave=False)
    frames: list[np.ndarray] = []
    for k, s in enumerate(iterator):
        hook = None
        if render and k == render_episode:
            hook = lambda e, o: frames.append(frame_of(e, o))  # noqa: E731
        records.append(run_episode(team, s, on_step=hook, max_steps=max_steps))
    summary = summarize(records, env.rsu_names)
    if render:
        write_gif(render, frames)
        summary["render"] = render
    return {"scenario": scenario, "ego": ego, "rsu": rsu, "seeds": {"first": seed, "count": episodes, "list": seeds},
            "overrides": list(overrides), "conventions": CONVENTIONS, **summary, "records": records}

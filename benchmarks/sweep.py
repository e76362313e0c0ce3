"""What a sweep costs: the delivery probe's share of an episode, and episodes/s with 1 and 2 workers.

Part 1 (``probe``): closed-loop episodes of ``idm-v2x`` with ``rsu-risk`` on
intersection-occluded, timed whole and inside the per-step probe of
:mod:`coopdrive.eval_delivery` (what reached the ego, and the JER size of every SDSM):
the baseline is the episode without the probe's time, in the same process, and the
ratio is episode time over that.

Part 2 (``workers``): one budget sweep of 2 cells (``risk`` at 150 and 600 B/s) run
into a fresh folder with 1 worker and again with 2, the same seeds: episodes/s and the
speed-up of the second worker.

    python benchmarks/sweep.py            # 6 probe episodes, 2 x 8 sweep episodes
    python benchmarks/sweep.py --quick    # 2 short episodes, 2 x 2 (< 1 min)

``--json`` ends the output with one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import coopdrive.eval as E  # noqa: E402
from coopdrive.environment.parallel import CoopDriveEnv  # noqa: E402
from coopdrive.eval_delivery import DeliveryProbe  # noqa: E402
from coopdrive.policies.team import PolicyTeam  # noqa: E402
from coopdrive.sweep.cells import budget_cells  # noqa: E402
from coopdrive.sweep.runner import run_cells  # noqa: E402
from coopdrive.sweep.store import SweepStore  # noqa: E402

SCENARIO = "intersection-occluded"


class TimedProbe(DeliveryProbe):
    """The probe, with the seconds spent in it summed over all instances."""

    spent_s = 0.0

    def _timed(self, name, *args):
        t0 = time.perf_counter()
        out = getattr(super(), name)(*args)
        TimedProbe.spent_s += time.perf_counter() - t0
        return out

    def after_reset(self):
        return self._timed("after_reset")

    def after_step(self, live):
        return self._timed("after_step", live)

    def ego_record(self, name):
        return self._timed("ego_record", name)

    def json_bytes_sent(self):
        return self._timed("json_bytes_sent")


def probe_share(episodes: int, max_steps: int | None) -> dict:
    (cell,) = budget_cells([SCENARIO], "idm-v2x", ["rsu-risk"], [1408.0])
    team = PolicyTeam(CoopDriveEnv(cell.scenario, overrides=cell.overrides), cell.ego, cell.rsu)
    E.run_episode(team, 999, max_steps=4)  # warm-up: imports, caches
    E.DeliveryProbe = TimedProbe
    try:
        TimedProbe.spent_s = 0.0
        t0 = time.perf_counter()
        steps = sum(E.run_episode(team, s, max_steps=max_steps)["steps"] for s in range(episodes))
        total = time.perf_counter() - t0
    finally:
        E.DeliveryProbe = DeliveryProbe
    without = total - TimedProbe.spent_s
    return {"episodes": episodes, "steps": steps, "episode_ms_per_step": 1000 * total / steps,
            "probe_ms_per_step": 1000 * TimedProbe.spent_s / steps, "probe_share": TimedProbe.spent_s / total,
            "ratio_with_over_without": total / without}


def sweep_rate(workers: int, episodes: int, max_steps: int | None) -> dict:
    cells = budget_cells([SCENARIO], "idm-v2x", ["rsu-risk"], [150.0, 600.0])
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        ran = run_cells(SweepStore(out), cells, range(episodes), workers=workers, max_steps=max_steps, progress=False)
        wall = time.perf_counter() - t0
    return {"workers": workers, "episodes": ran["episodes_run"], "wall_s": wall, "episodes_per_s": ran["episodes_run"] / wall}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="2 short episodes, 2 x 2 sweep episodes (< 1 min)")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    args = p.parse_args(argv)
    n_probe, n_sweep, max_steps = (2, 2, 20) if args.quick else (6, 8, None)
    probe = probe_share(n_probe, max_steps)
    print(f"probe ({SCENARIO}, idm-v2x / rsu-risk, {probe['episodes']} episodes, {probe['steps']} steps): "
          f"episode {probe['episode_ms_per_step']:.2f} ms/step, of which the probe {probe['probe_ms_per_step']:.2f} "
          f"({100 * probe['probe_share']:.1f} %); with / without the probe {probe['ratio_with_over_without']:.3f}x")
    rates = [sweep_rate(w, n_sweep, max_steps) for w in (1, 2)]
    for r in rates:
        print(f"sweep, {r['workers']} worker(s): {r['episodes']} episodes in {r['wall_s']:.1f} s, "
              f"{r['episodes_per_s']:.2f} episodes/s")
    speedup = rates[1]["episodes_per_s"] / rates[0]["episodes_per_s"]
    print(f"2 workers against 1: {speedup:.2f}x (2 workers include their processes' start-up; 1 runs in this process)")
    if args.json:
        print(json.dumps({"command": "benchmarks/sweep.py", "quick": args.quick, "probe": probe, "sweep": rates,
                          "ratio_2_over_1_workers": speedup, "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

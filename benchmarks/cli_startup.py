"""Startup benchmark: how long a fresh process takes to answer, against baselines
measured in the same run.

    python benchmarks/cli_startup.py            # median of 5 fresh processes each
    python benchmarks/cli_startup.py --quick    # median of 3 (about a minute on 2 shared cores)
    python benchmarks/cli_startup.py --json     # the last line is one JSON object
    python benchmarks/cli_startup.py --only help,sdsm-size   # a subset (and its baseline)

Each measurement starts a fresh Python process and takes the CPU time it used (user +
system, of the child, from ``resource.getrusage(RUSAGE_CHILDREN)`` before and after;
the machine is shared, so CPU time is steadier than wall time, which is reported
beside it). The ratio is the median CPU time over the median of its baseline, both
measured in this run:

- ``help``        ``coopdrive --help``            vs ``python -c "import numpy"``, target 3x
- ``sdsm-size``   ``coopdrive sdsm size``         vs ``import numpy``, target 6x
- ``sdsm-decode`` ``coopdrive sdsm decode HEX``   vs ``import numpy``, target 6x
- ``env-reset``   ``coopdrive.parallel_env("intersection-occluded").reset(seed=0)`` vs
  highway-env's ``gym.make("intersection-v0").reset(seed=0)``, target 2x

The V2X commands read the parsed ASN.1 modules from a cache that the first run after
installation writes (``coopdrive.v2x.schema.parsed_modules``); the benchmark runs them
with a fresh cache folder, reports that first, cold run on its own line
(``sdsm-size-cold``, no target) and takes the median over the runs after it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

NUMPY = "import numpy"
HIGHWAY = ("import warnings; warnings.simplefilter('ignore'); import gymnasium as gym, highway_env; "
           "gym.make('intersection-v0').reset(seed=0)")
COOPDRIVE_RESET = "import coopdrive; coopdrive.parallel_env('intersection-occluded').reset(seed=0)"


@dataclass(frozen=True)
class Measurement:
    """One row of the benchmark: a command, its baseline and the ratio it must meet."""

    name: str
    argv: tuple[str, ...]  # arguments after the interpreter
    baseline: str  # the name of the baseline row
    target: float | None  # [x] highest allowed ratio of median CPU times; None: reported only
    cold_cache: bool = False  # run with an empty ASN.1 cache folder (once)


def measurements(sdsm_hex: str) -> list[Measurement]:
    """Every row, baselines first."""
    return [
        Measurement("numpy", ("-c", NUMPY), "numpy", None),
        Measurement("highway-env-reset", ("-c", HIGHWAY), "highway-env-reset", None),
        Measurement("help", ("-m", "coopdrive.cli", "--help"), "numpy", 3.0),
        Measurement("sdsm-size-cold", ("-m", "coopdrive.cli", "sdsm", "size"), "numpy", None, cold_cache=True),
        Measurement("sdsm-size", ("-m", "coopdrive.cli", "sdsm", "size"), "numpy", 6.0),
        Measurement("sdsm-decode", ("-m", "coopdrive.cli", "sdsm", "decode", sdsm_hex), "numpy", 6.0),
        Measurement("env-reset", ("-c", COOPDRIVE_RESET), "highway-env-reset", 2.0),
    ]


def select(rows: list[Measurement], only: list[str] | None) -> list[Measurement]:
    """The rows named in ``only`` plus the baselines they are measured against."""
    if not only:
        return rows
    known = {m.name for m in rows}
    unknown = [n for n in only if n not in known]
    if unknown:
        raise ValueError(f"--only: got {unknown[0]!r}, expected some of {', '.join(sorted(known))}")
    wanted = set(only)
    wanted |= {m.baseline for m in rows if m.name in wanted}
    return [m for m in rows if m.name in wanted]


def ratio_row(m: Measurement, cpu: list[float], wall: list[float], base_cpu: list[float],
              base_wall: list[float]) -> dict:
    """The JSON row of one measurement from its runs' and its baseline's times [s]."""
    cpu_s, wall_s = statistics.median(cpu), statistics.median(wall)
    b_cpu, b_wall = statistics.median(base_cpu), statistics.median(base_wall)
    ratio = cpu_s / b_cpu if b_cpu > 0 else float("inf")
    return {"name": m.name, "command": " ".join(m.argv), "baseline": m.baseline, "runs": len(cpu),
            "cpu_s": cpu_s, "wall_s": wall_s, "baseline_cpu_s": b_cpu, "baseline_wall_s": b_wall,
            "ratio_cpu": ratio, "ratio_wall": wall_s / b_wall if b_wall > 0 else float("inf"),
            "target": m.target, "met": None if m.target is None else ratio <= m.target}


def run_once(argv: tuple[str, ...], env: dict[str, str]) -> tuple[float, float]:
    """(CPU s, wall s) of one fresh interpreter running ``argv``; its output is discarded."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {done.returncode}: {done.stderr.decode()[-500:]}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def sample_sdsm_hex() -> str:
    """A 16-object SDSM MessageFrame (vehicle content) as hex, the input of ``sdsm decode``."""
    from coopdrive.v2x.samples import sample_sdsm
    from coopdrive.v2x.sdsm import encode_sdsm

    return encode_sdsm(sample_sdsm(16), "vehicle").hex()


def run(repeat: int, only: list[str] | None = None) -> dict:
    rows = select(measurements(sample_sdsm_hex()), only)
    times: dict[str, tuple[list[float], list[float]]] = {}
    with tempfile.TemporaryDirectory(prefix="coopdrive-cache-") as cache:
        env = {**os.environ, "COOPDRIVE_CACHE_DIR": cache}
        for m in rows:  # cold first: the cache folder is empty until then
            if m.cold_cache:
                cpu, wall = run_once(m.argv, env)
                times[m.name] = ([cpu], [wall])
        if not any(m.cold_cache for m in rows) and any(m.argv[:2] == ("-m", "coopdrive.cli") for m in rows):
            run_once(("-m", "coopdrive.cli", "sdsm", "size"), env)  # fill the cache before the warm runs
        # interleave the rows within each round so load changes on the shared machine
        # fall on command and baseline alike
        for _ in range(repeat):
            for m in rows:
                if m.cold_cache:
                    continue
                cpu, wall = run_once(m.argv, env)
                times.setdefault(m.name, ([], []))
                times[m.name][0].append(cpu)
                times[m.name][1].append(wall)
    out = [ratio_row(m, *times[m.name], *times[m.baseline]) for m in rows]
    judged = [r["met"] for r in out if r["met"] is not None]
    return {"command": "benchmarks/cli_startup.py", "repeat": repeat, "measure": "cpu (user + sys of the child)",
            "rows": out, "all_met": all(judged), "python": platform.python_version(),
            "machine": platform.machine(), "cpus": os.cpu_count()}


def format_table(result: dict) -> str:
    lines = [f"fresh-process startup, median of {result['repeat']} runs; ratio = CPU time (user + sys) "
             f"over the baseline's in this run (Python {result['python']}, {result['cpus']} CPUs)",
             f"{'measurement':<20}{'CPU s':>7}{'wall s':>8}{'baseline':>19}{'base CPU s':>11}"
             f"{'ratio':>7}{'wall x':>8}{'target':>8}  met"]
    for r in result["rows"]:
        target = "-" if r["target"] is None else f"{r['target']:g}x"
        met = "-" if r["met"] is None else ("yes" if r["met"] else "NO")
        lines.append(f"{r['name']:<20}{r['cpu_s']:>7.2f}{r['wall_s']:>8.2f}{r['baseline']:>19}"
                     f"{r['baseline_cpu_s']:>11.2f}{r['ratio_cpu']:>6.2f}x{r['ratio_wall']:>7.2f}x{target:>8}  {met}")
    lines.append("all targets met" if result["all_met"] else "some targets NOT met")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="median of 3 runs instead of 5")
    parser.add_argument("--only", help="comma-separated measurements (their baselines run too)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    args = parser.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    try:
        result = run(3 if args.quick else 5, only)
    except ValueError as e:
        parser.exit(2, f"error: {e}\n")
    print(format_table(result))
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

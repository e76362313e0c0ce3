"""``coopdrive sweep budgets`` and ``coopdrive sweep robustness``: resumable experiments.

    coopdrive sweep budgets --scenario intersection-occluded multi-cav-intersection --ego idm-v2x \\
        --rsu none,nearest-k,aoi,risk,all --budgets 150,300,600,1408,3000 --episodes 100 --workers 2 --out runs/budgets
    coopdrive sweep robustness --scenario intersection-occluded --ego idm-v2x --rsu risk --axes all \\
        --episodes 50 --workers 2 --out runs/robustness
    coopdrive sweep robustness ... --log logs/S --checkpoint runs/x/planner   # + open loop on the log

Each cell (scenario, RSU policy, condition) runs the same seeds SEED .. SEED+N-1; the
per-episode records go to OUT/records as Parquet, and a rerun of the same command runs
only what is missing (a killed sweep resumes; a larger --episodes extends). Every run
ends by writing OUT/report.md, OUT/cells.csv, OUT/paired.csv and the PNG figures, and
with --json prints the analysed sweep as one JSON object on the last line.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time

from coopdrive.cli_args import AGENT_HELP, ArgumentValueError, expected, integer, number, scenario

DEFAULT_RSUS = "none,nearest-k,aoi,risk,all"
DEFAULT_BUDGETS = "150,300,600,1408,3000"
REFERENCE = "rsu-risk"


def _budgets(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(expected(text, "budgets in B/s, comma-separated, e.g. 150,300,600")) from None
    if not values or any(not v > 0 for v in values):
        raise argparse.ArgumentTypeError(expected(text, "budgets in B/s, each > 0, comma-separated"))
    return sorted(set(values))


def _axes(text: str) -> dict:
    from coopdrive.sweep.cells import parse_axes

    try:
        return parse_axes(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _common(p: argparse.ArgumentParser, rsu_default: str) -> None:
    from coopdrive.eval_cli import agents

    p.add_argument("--scenario", type=scenario, nargs="+", default=["intersection-occluded"],
                   help="one or more scenario presets (names or TOML paths; default intersection-occluded)")
    p.add_argument("--ego", type=agents, default=["idm-v2x"],
                   help=f"ego {AGENT_HELP} driving every ego of the scenario (default idm-v2x)")
    p.add_argument("--rsu", type=agents, default=rsu_default,
                   help=f"RSU {AGENT_HELP}, comma-separated: one line of cells each (default {rsu_default})")
    p.add_argument("--episodes", type=integer(1), default=20, help="episodes per cell (default 20)")
    p.add_argument("--seed", type=integer(0), default=0, help="first episode seed of every cell (default 0)")
    p.add_argument("--workers", type=integer(1), default=1, help="worker processes (default 1)")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep folder: records, report, CSV, figures")
    p.add_argument("--reference", default=REFERENCE,
                   help=f"RSU policy the paired comparisons take as A (default {REFERENCE})")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override for every cell, e.g. world.duration_s=30 (repeatable)")
    p.add_argument("--ego-set", dest="ego_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="ego preset override (repeatable)")
    p.add_argument("--max-steps", type=integer(1), default=None, help="cut episodes after this many 0.5 s steps")
    p.add_argument("--chunk", type=integer(1), default=5,
                   help="episodes per task and records file: what a kill can lose (default 5)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="end with one JSON object (the analysed sweep)")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep", help="resumable budget and robustness sweeps of RSU policies, with paired statistics and figures",
        description="Closed-loop sweeps over cells (scenario, RSU policy, condition), every cell on the same seeds. "
        "Records are kept in OUT/records (Parquet): rerunning the command resumes, a larger --episodes extends. "
        "Writes OUT/report.md, cells.csv, paired.csv and PNG figures.")
    sub = p.add_subparsers(dest="sweep", metavar="KIND", required=True)
    b = sub.add_parser("budgets", help="RSU policies x byte budgets: safety against bytes/s, Pareto front",
                       description="Every RSU policy at every budget (rsu-none once: it sends nothing). The budget "
                       "is each RSU's SDSM link fill rate; the egos' BSMs keep the scenario's link.")
    _common(b, DEFAULT_RSUS)
    b.add_argument("--budgets", type=_budgets, default=DEFAULT_BUDGETS,
                   help=f"byte budgets in B/s, comma-separated (default {DEFAULT_BUDGETS})")
    b.add_argument("--scope", choices=("per-rsu", "shared"), default="per-rsu",
                   help="per-rsu: every RSU gets the budget; shared: the N RSUs of a scenario split it evenly "
                   "(default per-rsu)")
    b.set_defaults(func=run, kind="budgets")
    r = sub.add_parser("robustness", help="RSU policies under degraded GNSS, latency, loss and perception",
                       description="Every RSU policy at every level of every axis: gnss_level (the OmniV2X paper's "
                       "levels 0..5), latency_s, loss (independent), burst_loss (Gilbert-Elliott), dropout, "
                       "detection_error_m. With --log and --checkpoint the axes the log replay supports are also "
                       "scored open loop on the log.")
    _common(r, "risk")
    r.add_argument("--axes", type=_axes, default="all",
                   help="axes with optional levels, e.g. 'gnss_level,loss=0:0.1:0.3' or all (default all)")
    g = r.add_argument_group("open loop (optional)")
    g.add_argument("--log", metavar="DIR", help="also score --checkpoint open loop on this log, replayed per level")
    g.add_argument("--checkpoint", metavar="PATH", help="OmniV2X checkpoint folder scored with --log")
    g.add_argument("--split", choices=("train", "val", "test", "all"), default="test", help="the log's split")
    g.add_argument("--sample-steps", type=integer(1), default=20, help="Euler steps of the checkpoint (default 20)")
    g.add_argument("--fraction", type=number(0, 1, low_open=True), default=1.0,
                   help="seeded share of the split's episodes (default 1)")
    r.set_defaults(func=run, kind="robustness")


def _presets(args) -> dict[str, str]:
    """The TOML text of every scenario and agent preset the sweep used, for its report."""
    from coopdrive.config import resolve_preset

    return {n: resolve_preset(kind, n).read_text()
            for kind, names in (("envs", args.scenario), ("agents", [*args.ego, *args.rsu])) for n in names}


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from coopdrive.config import ConfigError
    from coopdrive.data.atomic import atomic_write_text
    from coopdrive.policies.registry import agent_preset
    from coopdrive.sweep import analysis, cells as C
    from coopdrive.sweep.report import write_report
    from coopdrive.sweep.runner import run_cells
    from coopdrive.sweep.store import SweepStore

    if len(args.ego) != 1:
        raise ArgumentValueError("--ego", "a sweep drives one ego preset (run one sweep per ego preset)")
    ego = args.ego[0]
    try:
        reference = agent_preset(args.reference)
    except ConfigError as e:
        raise ArgumentValueError("--reference", str(e)) from None
    if args.kind == "budgets":
        cells = C.budget_cells(args.scenario, ego, args.rsu, args.budgets, args.scope, tuple(args.ego_overrides),
                               tuple(args.overrides))
    else:
        if bool(args.log) != bool(args.checkpoint):
            raise ArgumentValueError("--log" if args.checkpoint else "--checkpoint",
                                     "open-loop robustness needs both --log DIR and --checkpoint PATH")
        # checked before the closed loop runs, not after it
        if args.log and not (Path(args.log) / "manifest.json").is_file():
            raise ArgumentValueError("--log", expected(args.log, "a log folder with a manifest.json"))
        if args.checkpoint and not Path(args.checkpoint).is_dir():
            raise ArgumentValueError("--checkpoint", expected(args.checkpoint, "an OmniV2X checkpoint folder"))
        cells = C.robustness_cells(args.scenario, ego, args.rsu, args.axes, tuple(args.ego_overrides),
                                   tuple(args.overrides))
    out = Path(args.out)
    store = SweepStore(out)
    seeds = list(range(args.seed, args.seed + args.episodes))
    started = time.perf_counter()
    ran = run_cells(store, cells, seeds, workers=args.workers, chunk=args.chunk, max_steps=args.max_steps,
                    progress=not args.no_progress)
    summaries = [analysis.cell_summary(store, c, seeds) for c in cells]
    command_line = "coopdrive " + shlex.join(getattr(args, "argv", sys.argv[1:]))
    doc = {"command_line": command_line, "kind": args.kind, "scenarios": list(args.scenario), "ego": ego,
           "rsus": list(args.rsu), "seeds": seeds, "workers": args.workers, "reference": reference,
           "scope": getattr(args, "scope", None), "run": ran, "cells": summaries,
           "paired": analysis.paired_comparisons(store, cells, seeds, reference),
           "pareto": {s: analysis.pareto_front([x for x in summaries if x["scenario"] == s])
                      for s in args.scenario} if args.kind == "budgets" else {},
           "presets": _presets(args)}
    if args.kind == "robustness" and args.log:
        from coopdrive.sweep.open_loop import open_loop_rows

        doc["open_loop"] = open_loop_rows(out, args.log, args.checkpoint, args.axes, split=args.split,
                                          fraction=args.fraction, steps=args.sample_steps)
    doc["run"]["total_s"] = time.perf_counter() - started
    doc["history"] = _record_run(out, doc["command_line"], doc["run"])
    written = write_report(out, doc)
    atomic_write_text(out / "sweep.json", json.dumps({k: v for k, v in doc.items() if k != "presets"},
                                                     default=float, indent=1))
    print(format_summary(doc))
    print(f"wrote {', '.join(str(p) for p in written)}")
    if args.json:
        print(json.dumps({"command": f"sweep {args.kind}", **{k: v for k, v in doc.items() if k != "presets"}},
                         default=float))
    return 0


def _record_run(out, command_line: str, run: dict) -> dict:
    """Append this invocation to ``OUT/runs.jsonl`` and total every run into the folder:
    a resumed sweep's report still says what the whole sweep cost."""
    log = out / "runs.jsonl"
    if run["episodes_run"]:
        with open(log, "a") as f:
            f.write(json.dumps({"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "command_line": command_line,
                                "episodes_run": run["episodes_run"], "wall_s": round(run["wall_s"], 1)}) + "\n")
    runs = []
    for line in log.read_text().splitlines() if log.exists() else []:
        try:
            runs.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by a kill mid-write: that run's figures are lost, the others are not
    return {"runs": len(runs), "episodes_run": sum(r["episodes_run"] for r in runs),
            "wall_s": sum(r["wall_s"] for r in runs)}


def format_summary(doc: dict) -> str:
    """A short plain-text table of the cells: collision, bytes, delivered share."""
    from coopdrive.sweep.report import condition_label

    lines = [f"{doc['kind']} sweep: {len(doc['cells'])} cells x {len(doc['seeds'])} episodes "
             f"(seeds {doc['seeds'][0]}..{doc['seeds'][-1]}); ran {doc['run']['episodes_run']} now, "
             f"{doc['run']['episodes_on_disk']} on disk, {doc['run']['wall_s']:.0f} s"]
    head = f"{'scenario':<26}{'rsu':<16}{'condition':<22}{'collision %':>13}{'B/s on air':>12}{'delivered %':>13}"
    lines += [head, "-" * len(head)]
    for s in doc["cells"]:
        cond = condition_label(s)
        d = s["delivered_share"]["mean"]
        lines.append(f"{s['scenario']:<26}{s['rsu']:<16}{cond:<22}{100 * s['collision']['rate']:>13.1f}"
                     f"{s['air_bytes_per_s']['mean']:>12.0f}{'-' if d != d else f'{100 * d:.0f}':>13}")
    return "\n".join(lines)

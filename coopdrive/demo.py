"""``coopdrive demo``: the main job, end to end in under 3 minutes.

The shipped OmniV2X planner (the ``omniv2x`` ego) drives the occluded intersection three
times per seed, with the RSU sending nothing, its risk-ranked tracks, or all its tracks
at the scenario's byte budget; the
privileged expert (which sees through buildings) and the camera-only ego run beside it
as references. It prints one table with 95 % intervals, writes a bar chart
(``demo.png``), a JSON report with every row's per-episode records (``demo.json``) and
a GIF (``demo.gif``) of one seed with the ego without V2X on the left and with V2X on
the right, chosen where their outcomes differ (:mod:`coopdrive.demo_gif`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from coopdrive.cli_args import integer

SCENARIO = "intersection-occluded"
DEFAULT_EPISODES = 5  # per row: the whole demo then runs in about 2 minutes on 2 cores


@dataclass(frozen=True)
class DemoRow:
    """One row of the demo's table: a label, the ego and RSU presets, scenario overrides.
    ``{budget}`` in the label is replaced by the scenario's V2X budget [B/s]."""

    label: str
    ego: str
    rsu: str
    overrides: tuple[str, ...] = ()


ROWS = (
    DemoRow("OmniV2X, no V2X", "omniv2x", "rsu-none"),
    DemoRow("OmniV2X, V2X: risk, {budget} B/s", "omniv2x", "rsu-risk"),
    DemoRow("OmniV2X, V2X: all, {budget} B/s", "omniv2x", "rsu-all"),
    DemoRow("expert (privileged)", "expert", "rsu-none"),
    DemoRow("camera only", "idm-camera", "rsu-none"),
)
GIF_SIDES = (0, 1)  # indices into ROWS: the GIF's left (no V2X) and right (V2X) side


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="the main job: V2X vs no V2X at the occluded intersection, table + plot + GIF",
        description="Drive the ego through the occluded intersection with the RSU sending nothing, its "
        "risk-ranked tracks or all its tracks at the scenario's byte budget, beside the privileged expert "
        "and the camera-only ego; print the table, write demo.png, demo.json (every row's per-episode "
        "records) and demo.gif (one seed, no V2X left, V2X right, chosen where the outcomes differ) "
        "into --out.")
    p.add_argument("--episodes", type=integer(1), default=DEFAULT_EPISODES,
                   help=f"episodes per row (default {DEFAULT_EPISODES}; more for a firmer table)")
    p.add_argument("--seed", type=integer(0), default=0, help="first episode seed (default 0)")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override applied to every row (repeatable), e.g. world.duration_s=30")
    p.add_argument("--no-progress", action="store_true", help="no progress lines or bars")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    p.set_defaults(func=run)


def row_labels(overrides: tuple[str, ...] = ()) -> list[str]:
    """The rows' labels with the V2X budget [B/s] of the scenario under ``overrides``."""
    from coopdrive.scenario import load_scenario

    labels = []
    for row in ROWS:
        channel = load_scenario(SCENARIO, (*row.overrides, *overrides)).channel
        labels.append(row.label.format(budget=f"{channel.default.budget_bytes_per_s:g}"))
    return labels


def run(args: argparse.Namespace) -> int:
    from coopdrive import demo_gif
    from coopdrive.eval import evaluate
    from coopdrive.eval_cli import format_table

    progress = not args.no_progress
    out = Path(args.out)
    labels = row_labels(tuple(args.overrides))  # checks the overrides before any episode runs
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, (row, label) in enumerate(zip(ROWS, labels)):
        if progress:
            print(f"row {k + 1}/{len(ROWS)}: {label} ({row.ego} / {row.rsu}) ...", file=sys.stderr, flush=True)
        summary = evaluate(SCENARIO, row.ego, row.rsu, args.episodes, args.seed,
                           overrides=(*row.overrides, *args.overrides), progress=progress)
        rows.append({**summary, "label": label})
    print(format_table([{**r, "rsu": r["label"]} for r in rows]))  # the label names policy and budget
    plot = out / "demo.png"
    _plot(rows, plot)

    left, right = (rows[i] for i in GIF_SIDES)
    seed, reason, differs = demo_gif.choose_episode(left["records"], right["records"])
    if progress:
        print(f"gif: re-simulating seed {seed} with rendering ...", file=sys.stderr, flush=True)
    matches, states = {}, []
    for i in GIF_SIDES:
        side = rows[i]
        record, panel = demo_gif.render_episode(SCENARIO, ROWS[i].ego, ROWS[i].rsu, seed,
                                       (*ROWS[i].overrides, *args.overrides))
        table_record = next(r for r in side["records"] if r["seed"] == seed)
        matches[side["label"]] = record == table_record
        states.append(panel)
    titles = (left["label"], right["label"])
    header = f"{SCENARIO}, seed {seed}, ego {ROWS[GIF_SIDES[1]].ego}"
    gif = out / "demo.gif"
    demo_gif.write_side_by_side_gif(gif, demo_gif.side_by_side(states[0], states[1], titles, header))
    print(f"gif: {reason}")
    if not all(matches.values()):
        print(f"gif: the re-simulated episode differs from the table's record for "
              f"{', '.join(k for k, v in matches.items() if not v)}", file=sys.stderr)

    report = {"command": "demo", "scenario": SCENARIO, "episodes": args.episodes, "seed": args.seed,
              "plot": str(plot), "gif": str(gif), "gif_seed": seed, "gif_reason": reason,
              "gif_outcomes_differ": differs, "gif_sides": list(titles),
              "gif_matches_table": all(matches.values()), "gif_record_matches": matches, "rows": rows}
    _write_atomic(out / "demo.json", json.dumps(report, indent=1, default=float))
    print(f"wrote {plot}, {gif} and {out / 'demo.json'}")
    if args.json:
        print(json.dumps(report, default=float))
    return 0


def _plot(rows: list[dict], path: Path) -> None:
    """Collision rate and route completion per row, with their 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r['ego']}: {r['label']}" for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for ax, key, value, title in ((axes[0], "collision", "rate", "collision rate"),
                                  (axes[1], "route_completion", "mean", "route completion")):
        mean = [r[key][value] for r in rows]
        low = [max(r[key][value] - r[key]["low"], 0.0) for r in rows]
        high = [max(r[key]["high"] - r[key][value], 0.0) for r in rows]
        ax.barh(labels, mean, xerr=[low, high], color="#4a78b5", capsize=3)
        ax.set_xlim(0, 1)
        ax.set_title(f"{title} (95 % CI)")
        ax.invert_yaxis()
    axes[1].set_yticklabels([])
    fig.suptitle(f"{SCENARIO}: the ego without and with V2X, {rows[0]['episodes']} episodes per row")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)

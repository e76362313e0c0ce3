"""A sweep's outputs: ``report.md``, ``cells.csv``, ``paired.csv`` and PNG figures.

:func:`write_report` takes the analysed sweep (the dict :func:`coopdrive.sweep.cli`
builds: the command, seeds, cells' summaries, paired comparisons, Pareto fronts) and
writes, into the sweep folder:

- ``report.md``: the exact command, the seeds, the wall time, per scenario a table of
  every cell (95 % intervals), the paired comparisons, per-ego tables in multi-ego
  scenarios, the figures, and each cell's overrides;
- ``cells.csv`` (one row per cell) and ``paired.csv`` (one row per comparison);
- budget sweeps: ``budget_<scenario>.png``, collision and at-fault rates and the share
  of hidden road users on the ego's path delivered in time against the bytes on the
  air, one line per RSU policy with its intervals, and the Pareto front;
- robustness sweeps: ``robustness_<scenario>.png``, collision rate and delivered share
  against each axis's level, and with a log and checkpoint the open-loop table.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from coopdrive.data.atomic import atomic_write_text
from coopdrive.eval_cli import interval_text
from coopdrive.sweep.cells import AXES, SILENT_RSU

CSV_COLUMNS = ("scenario", "ego", "rsu", "axis", "value", "episodes", "collision", "at_fault", "arrived",
               "route_completion", "progress_m", "min_ttc_s", "air_bytes_per_s", "air_json_bytes_per_s",
               "received_bytes_per_s", "delivered_share", "info_age_s")


def _value(x: dict) -> float:
    """The figure of a summary entry: a rate's rate, a mean's mean."""
    return x["rate"] if "rate" in x else x["mean"]


def _csv_row(s: dict, pareto: set[str]) -> dict:
    row = {k: s[k] for k in ("scenario", "ego", "rsu", "axis", "value", "episodes")}
    for key in CSV_COLUMNS[6:]:
        x = s[key]
        row[key] = _value(x)
        row[f"{key}_low"], row[f"{key}_high"] = x["low"], x["high"]
    row["delivered_of"] = s["delivered_share"]["of"]
    row["pareto"] = s["key"] in pareto
    row["key"] = s["key"]
    return row


def _write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def _paired_csv_rows(paired: list[dict]) -> list[dict]:
    out = []
    for p in paired:
        row = {k: p[k] for k in ("scenario", "ego", "axis", "value", "a", "b")}
        for flag in ("collision", "at_fault"):
            row[f"{flag}_only_a"], row[f"{flag}_only_b"] = p[flag]["only_a"], p[flag]["only_b"]
            row[f"{flag}_mcnemar_p"] = p[flag]["p_value"]
        for key in ("route_completion", "progress_m", "min_ttc_s"):
            d = p[key]
            row[f"{key}_diff"], row[f"{key}_low"], row[f"{key}_high"] = d["mean"], d["low"], d["high"]
        row["seeds"] = p["collision"]["seeds"]
        out.append(row)
    return out


def condition_label(s: dict) -> str:
    """How a cell's condition reads in a table: ``150 B/s``, ``-`` for the silent policy, ``loss 0.3``."""
    if s["axis"] == "budget":
        return "-" if s["rsu"] == SILENT_RSU else f"{s['value']:g} B/s"
    return f"{s['axis']} {s['value']:g}"


def _markdown(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]


def _drive(x: dict) -> tuple[str, str, str]:
    """Route completion, progress and min TTC of a summary (or paired differences)."""
    return (interval_text(x["route_completion"], digits=3), interval_text(x["progress_m"], digits=1),
            interval_text(x["min_ttc_s"], digits=2))


def _cell_table(summaries: list[dict], pareto: set[str]) -> list[str]:
    head = ("RSU policy", "condition", "collision %", "at-fault %", "route compl.", "progress m", "min TTC s",
            "on air B/s (UPER)", "per RSU", "JSON B/s", "rx B/s per ego", "hidden delivered %", "info age s", "front")
    rows = []
    for s in summaries:
        d = s["delivered_share"]
        rows.append((s["rsu"], condition_label(s), interval_text(s["collision"], 100, 1),
                     interval_text(s["at_fault"], 100, 1), *_drive(s), interval_text(s["air_bytes_per_s"], digits=0),
                     " ".join(f"{n}: {v['mean']:.0f}" for n, v in s["bytes_per_s"].items()),
                     f"{s['air_json_bytes_per_s']['mean']:.0f}", f"{s['received_bytes_per_s']['mean']:.0f}",
                     f"{interval_text(d, 100, 0)} of {d['of']}", interval_text(s["info_age_s"], digits=2),
                     "yes" if s["key"] in pareto else ""))
    return _markdown(head, rows)


def _paired_table(paired: list[dict]) -> list[str]:
    head = ("condition", "A", "B", "collisions A only / B only", "McNemar p", "at fault A only / B only",
            "McNemar p", "route compl. A-B", "progress m A-B", "min TTC s A-B")
    rows = []
    for p in paired:
        c, f = p["collision"], p["at_fault"]
        cond = f"{p['value']:g} B/s" if p["axis"] == "budget" else f"{p['axis']} {p['value']:g}"
        rows.append((cond, p["a"], p["b"], f"{c['only_a']} / {c['only_b']}", f"{c['p_value']:.3f}",
                     f"{f['only_a']} / {f['only_b']}", f"{f['p_value']:.3f}", *_drive(p)))
    return _markdown(head, rows)


def _per_ego_table(summaries: list[dict]) -> list[str]:
    head = ("RSU policy", "condition", "ego", "collision %", "route compl.", "rx B/s", "hidden delivered %")
    rows = []
    for s in summaries:
        for ego, e in s.get("per_ego", {}).items():
            d = e["delivered_share"]
            rows.append((s["rsu"], condition_label(s), ego, interval_text(e["collision"], 100, 1),
                         interval_text(e["route_completion"], digits=3), f"{e['received_bytes_per_s']['mean']:.0f}",
                         f"{interval_text(d, 100, 0)} of {d['of']}"))
    return _markdown(head, rows)


def _errorbar(ax, xs, ys, los, his, **kw):
    kw.setdefault("marker", "o")
    ax.errorbar(xs, ys, yerr=[[y - lo for y, lo in zip(ys, los)], [hi - y for y, hi in zip(ys, his)]],
                capsize=3, **kw)


PANELS = (("collision", "episodes with a collision [%]"), ("at_fault", "episodes with an at-fault collision [%]"),
          ("delivered_share", "hidden users on the path delivered in time [%]"))
MARKERS = "osD^vP*X"


def _merged(points: list[dict]) -> list[tuple[float, list[dict]]]:
    """Points of one policy by bytes on the air, those within 1 B/s merged: budgets the
    policy does not fill (it had nothing more to send) give the same episodes."""
    out: list[tuple[float, list[dict]]] = []
    for s in sorted(points, key=lambda s: s["air_bytes_per_s"]["mean"]):
        x = s["air_bytes_per_s"]["mean"]
        if out and abs(out[-1][0] - x) < 1.0:
            out[-1][1].append(s)
        else:
            out.append((x, [s]))
    return out


def budget_figure(path: Path, scenario: str, summaries: list[dict], pareto: set[str]) -> None:
    """Collision %, at-fault % and hidden-delivered % against the bytes on the air, one
    line per RSU policy (the silent policy as a band), the Pareto front on collisions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PANELS), figsize=(15, 4.4))
    for s in (s for s in summaries if s["rsu"] == SILENT_RSU):  # sends nothing: a level across the plot
        for ax, (key, _) in zip(axes[:2], PANELS[:2]):
            ax.axhline(100 * s[key]["rate"], color="grey", linestyle="--", label=f"{SILENT_RSU} (0 B/s)")
            ax.axhspan(100 * s[key]["low"], 100 * s[key]["high"], color="grey", alpha=0.12)
    policies = sorted({s["rsu"] for s in summaries} - {SILENT_RSU})
    for k, rsu in enumerate(policies):
        merged = _merged([s for s in summaries if s["rsu"] == rsu])
        for ax, (key, _) in zip(axes, PANELS):
            pts = [(x, group) for x, group in merged if not math.isnan(_value(group[0][key]))]
            if not pts:
                continue
            xs = [x for x, _ in pts]
            first = [g[0][key] for _, g in pts]
            _errorbar(ax, xs, [100 * _value(v) for v in first], [100 * v["low"] for v in first],
                      [100 * v["high"] for v in first], label=rsu, marker=MARKERS[k % len(MARKERS)])
            if key == "collision":
                for x, group in pts:
                    ax.annotate(", ".join(f"{g['value']:g}" for g in group), (x, 100 * _value(group[0][key])),
                                textcoords="offset points", xytext=(4, 3), fontsize=7, color="grey")
    front = sorted((s for s in summaries if s["key"] in pareto), key=lambda s: s["air_bytes_per_s"]["mean"])
    if front:
        axes[0].step([s["air_bytes_per_s"]["mean"] for s in front], [100 * s["collision"]["rate"] for s in front],
                     where="post", color="black", alpha=0.3, linewidth=5, label="Pareto front", zorder=0)
    for ax, (_, label) in zip(axes, PANELS):
        ax.set_xlabel("bytes/s on the air, all RSUs (UPER)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{scenario}, ego {summaries[0]['ego']}: {summaries[0]['episodes']} episodes per cell, the same "
                 "seeds; 95 % intervals; the budgets [B/s] by each point", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def robustness_figure(path: Path, scenario: str, summaries: list[dict]) -> None:
    """Collision % (top) and hidden-delivered % (bottom) against each axis's level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes_names = [a for a in AXES if any(s["axis"] == a for s in summaries)]
    fig, grid = plt.subplots(2, len(axes_names), figsize=(3.2 * len(axes_names), 5.6), squeeze=False)
    for j, axis in enumerate(axes_names):
        for rsu in sorted({s["rsu"] for s in summaries}):
            pts = sorted((s for s in summaries if s["axis"] == axis and s["rsu"] == rsu), key=lambda s: s["value"])
            for i, key in enumerate(("collision", "delivered_share")):
                vals = [(s["value"], 100 * _value(s[key]), 100 * s[key]["low"],
                         100 * s[key]["high"]) for s in pts]
                vals = [v for v in vals if not math.isnan(v[1])]
                if vals:
                    _errorbar(grid[i][j], *zip(*vals), label=rsu)
        grid[0][j].set_title(f"{axis} [{AXES[axis].unit}]", fontsize=9)
        grid[1][j].set_xlabel(AXES[axis].unit)
        for i in range(2):
            grid[i][j].grid(alpha=0.3)
    grid[0][0].set_ylabel("collision [%]")
    grid[1][0].set_ylabel("hidden delivered in time [%]")
    grid[0][0].legend(fontsize=7)
    fig.suptitle(f"{scenario}, ego {summaries[0]['ego']}: {summaries[0]['episodes']} episodes per cell, "
                 "same seeds; 95 % intervals", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(folder: Path, doc: dict) -> list[Path]:
    """Write the report, CSVs and figures of the analysed sweep ``doc``; their paths."""
    folder = Path(folder)
    written = []
    summaries, paired = doc["cells"], doc["paired"]
    pareto = {k for keys in doc.get("pareto", {}).values() for k in keys}
    _write_csv(folder / "cells.csv", [_csv_row(s, pareto) for s in summaries])
    _write_csv(folder / "paired.csv", _paired_csv_rows(paired))
    written += [folder / "cells.csv", folder / "paired.csv"]
    seeds = doc["seeds"]
    lines = [f"# coopdrive sweep {doc['kind']}", "",
             f"    {doc['command_line']}", "",
             f"- seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} episodes per cell), the same for every cell of a "
             "scenario (common random numbers)",
             f"- {len(summaries)} cells; {doc['run']['episodes_run']} episodes run by this command, "
             f"{doc['run']['episodes_on_disk']} found on disk; wall time {doc['run']['wall_s']:.0f} s "
             f"with {doc['workers']} worker(s)",
             f"- all {doc['history']['runs']} run(s) into this folder (runs.jsonl): "
             f"{doc['history']['episodes_run']} episodes in {doc['history']['wall_s'] / 60:.1f} min of wall time",
             f"- budget scope: {doc.get('scope', '-')}; reference policy of the paired comparisons: {doc['reference']}",
             "- intervals: 95 %; Wilson score for rates, seeded percentile bootstrap for means, episode bootstrap "
             "for pooled shares; paired: exact McNemar on the discordant seeds, paired bootstrap of the per-seed "
             "difference", ""]
    for scenario in doc["scenarios"]:
        rows = [s for s in summaries if s["scenario"] == scenario]
        lines += [f"## {scenario}", ""]
        fig = folder / (f"budget_{scenario}.png" if doc["kind"] == "budgets" else f"robustness_{scenario}.png")
        if doc["kind"] == "budgets":
            budget_figure(fig, scenario, rows, pareto)
        else:
            robustness_figure(fig, scenario, rows)
        written.append(fig)
        lines += [f"![{scenario}]({fig.name})", ""]
        lines += _cell_table(rows, pareto) + [""]
        pr = [p for p in paired if p["scenario"] == scenario]
        if pr:
            lines += [f"Paired on the same seeds: {doc['reference']} against each policy, each policy against "
                      f"{SILENT_RSU}, and along a robustness axis each level against its first:", ""]
            lines += _paired_table(pr) + [""]
        if any("per_ego" in s for s in rows):
            lines += ["Per ego:", ""] + _per_ego_table(rows) + [""]
    if doc.get("open_loop"):
        src = doc["open_loop"][0]["source"]
        lines += ["## Open loop", "", f"`{src['checkpoint']}` on `{src['log']}` (split {src['split']}, "
                  f"{src['steps']} Euler steps), the log's V2X replayed at each level; loss has no replay.", "",
                  "| axis | level | samples | L2 avg m (UniAD) | L2 avg m (VAD) | collision 3 s % | PDMS |",
                  "|---|---|---|---|---|---|---|"]
        for r in doc["open_loop"]:
            lines.append(f"| {r['axis']} | {r['value']:g} | {r['samples']} | {r['l2_uniad_avg']:.3f} | "
                         f"{r['l2_vad_avg']:.3f} | {r['collision_3s']:.2f} | {r['pdms']:.3f} |")
        lines.append("")
    lines += ["## Cells", "", "Each cell is `coopdrive eval --scenario S --ego E --rsu R` with these `--set` overrides:", ""]
    for s in summaries:
        sets = " ".join(f"--set '{o}'" for o in s["overrides"]) or "(none)"
        lines += [f"- `{s['key']}`: {sets}"]
    lines += ["", "## Presets", ""]
    for name, text in doc.get("presets", {}).items():
        lines += [f"`{name}`:", "", "```toml", text.rstrip(), "```", ""]
    atomic_write_text(folder / "report.md", "\n".join(lines) + "\n")
    written.append(folder / "report.md")
    return written

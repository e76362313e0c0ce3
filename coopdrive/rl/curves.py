"""Learning curves of an RL run: ``metrics.csv`` -> ``curves.png``.

Three panels against env frames: the episode return, the collision rate and the route
completion of the episodes that ended, each pooled over a window of iterations
(episode-weighted: an iteration in which few episodes ended counts little); for the RSU
also the bytes it put on the air per second.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

WINDOW = 10  # iterations pooled per point


def pooled_curves(rows: list[dict[str, str]], window: int = WINDOW) -> dict[str, list[float]]:
    """{"frames", "return", "collision", "route_completion", ["bytes_per_s"]}: episode-weighted
    means over the ``window`` iterations up to each row."""
    out: dict[str, list[float]] = {"frames": [], "return": [], "collision": [], "route_completion": []}
    has_bytes = bool(rows) and "bytes_per_s" in rows[0]
    if has_bytes:
        out["bytes_per_s"] = []
    for i, row in enumerate(rows):
        span = rows[max(0, i - window + 1):i + 1]
        weights = [int(r["episodes"]) for r in span]
        total = sum(weights)
        out["frames"].append(int(row["frames"]))
        for key in ("return", "collision", "route_completion"):
            out[key].append(sum(w * float(r[key]) for w, r in zip(weights, span) if w) / total if total else math.nan)
        if has_bytes:
            out["bytes_per_s"].append(sum(float(r["bytes_per_s"]) for r in span) / len(span))
    return out


def plot_curves(metrics_csv: Path, path: Path, title: str) -> Path | None:
    """Draw ``curves.png`` from a run's metrics; None when there is nothing to draw yet."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(metrics_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    c = pooled_curves(rows)
    panels = [("return", "episode return"), ("collision", "collision rate"), ("route_completion", "route completion")]
    if "bytes_per_s" in c:
        panels.append(("bytes_per_s", "RSU B/s on the air"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels):
        ax.plot(c["frames"], c[key], color="tab:blue")
        ax.set_xlabel("env frames")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title} (episode-weighted, {WINDOW}-iteration window)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path

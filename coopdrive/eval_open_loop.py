"""Open-loop evaluation: a planner's 3 s plans on logged rows, scored against the log.

:func:`evaluate_open_loop` iterates a :class:`~coopdrive.data.LogDataset` split in
batches, asks a planner for one plan per row and scores it with
:mod:`coopdrive.metrics.planning` (L2 in the UniAD and VAD conventions, collision
rates under both skip rules) and :mod:`coopdrive.metrics.pdms` (NAVSIM v1.1 PDMS
adapted to 3 s, with its sub-scores). A planner is any callable

    plan(batch: dict[str, Tensor], extras: list[dict], generator: torch.Generator) -> (B, 6, 2)

returning float32 step-wise displacements [m] in the ego frame (a Tensor or an array);
``batch`` is the planner's tensor dict as the DataLoader stacks it, ``extras`` the
rows' :meth:`~coopdrive.data.LogDataset.extras` (identifiers, poses, speed, future
boxes: what a baseline may read, and what a learnt planner must not). Built in:
``constant-velocity`` (the logged speed held straight ahead), ``expert`` / ``log`` (the
logged future itself: the sanity row, L2 0) and :func:`checkpoint_planner` (an OmniV2X
checkpoint, sampled with ``model.sample(batch, steps=20, generator=...)``).

The drivable area, static obstacles and speed limit of a row come from its log's
manifest: the scenario's resolved config rebuilds the road layout
(:func:`coopdrive.metrics.road_area.road_area_of`) and the episode seed the World's
occluders. A log whose scenario is not one of the simulator's (the synthetic source)
has no road: its rows get L2 and collision, and PDMS is reported as unavailable.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
import torch

from coopdrive.conventions import PLAN_DT_S, PLAN_STEPS
from coopdrive.data import LogDataset
from coopdrive.stats import bootstrap_interval, wilson
from coopdrive.metrics import pdms as P
from coopdrive.metrics import planning as M
from coopdrive.metrics.pdms_scene import Scene, agent_timeline
from coopdrive.metrics.road_area import RoadArea

Planner = Callable[[dict, list, torch.Generator], Any]
ROAD_SECTIONS = ("world", "occluders")  # the sections of a logged scenario config a PDMS scene reads
SAMPLE_STEPS = 20  # Euler steps of a flow checkpoint's sampling (the OmniV2X paper's)
CONVENTIONS = {
    "l2_uniad": M.L2_CONVENTIONS["uniad"],
    "l2_vad": M.L2_CONVENTIONS["vad"],
    "l2_mask": "future steps without ground truth are masked out (not counted as 0 error)",
    "collision": "ego box (own size, heading from consecutive waypoints) vs the logged boxes of every other road "
                 "user (vehicles and VRUs) at the same time; rate at t = share of samples with a collision at or "
                 "before t",
    "collision_skip_rules": M.SKIP_RULES,
    "pdms": "NAVSIM v1.1 PDMS adapted to 3 s: NC * DAC * (5 TTC + 5 EP + 2 C) / 12 per sample, then averaged; "
            "plan interpolated to 0.1 s and LQR-tracked on a kinematic bicycle for 30 steps; EP against 15 "
            "PDM-Closed-style IDM proposals",
    "interval": "95 %: percentile bootstrap for means, Wilson score for rates (coopdrive.stats)",
}


# --------------------------------------------------------------------------- planners
def constant_velocity_planner(batch: dict, extras: list, generator: torch.Generator) -> torch.Tensor:
    """The logged speed held straight ahead for 3 s (a baseline: it reads ``speed_mps``)."""
    speed = torch.tensor([e["speed_mps"] for e in extras], dtype=torch.float32)
    disp = torch.zeros(len(extras), PLAN_STEPS, 2)
    disp[..., 0] = speed[:, None] * PLAN_DT_S
    return disp


def log_planner(batch: dict, extras: list, generator: torch.Generator) -> torch.Tensor:
    """The logged future itself (``disp``): the sanity row, L2 0 by construction."""
    return batch["disp"].to(torch.float32)


PLANNERS: dict[str, Planner] = {"constant-velocity": constant_velocity_planner, "expert": log_planner,
                                "log": log_planner}
CHECKPOINT_PLANNERS = {"checkpoint": True, "checkpoint-no-v2x": False}  # name -> does it get the V2X objects
BUILT_IN = tuple(PLANNERS) + tuple(CHECKPOINT_PLANNERS)


def checkpoint_planner(path: str, steps: int = SAMPLE_STEPS, device: str = "cpu") -> tuple[Planner, Any]:
    """(planner, model) for an OmniV2X checkpoint folder (``omniv2x.load_planner``); the
    planner samples ``model.sample(batch, steps=steps, generator=...)`` (a flow
    planner's ``steps`` Euler steps; an autoregressive one ignores noise)."""
    import omniv2x

    model = omniv2x.load_planner(path).to(device)
    model.eval()

    def plan(batch: dict, extras: list, generator: torch.Generator) -> torch.Tensor:
        inputs = {k: v.to(device) for k, v in batch.items() if k != "disp"}
        with torch.no_grad():
            return model.sample(inputs, steps=steps, generator=generator).float().cpu()

    return plan, model


# --------------------------------------------------------------------------- the road of a row
class Roads:
    """Road areas and speed limits of the rows of logs, rebuilt once per (log, scenario)
    from the manifest's resolved scenario config, with each episode's static obstacles."""

    def __init__(self, dataset: LogDataset):
        self._configs = {str(root): m.configs for root, m in zip(dataset.roots, dataset.manifests)}
        self._layouts: dict[tuple[str, str], tuple[Any, Any] | None] = {}
        self._areas: dict[tuple[str, str], RoadArea] = {}
        self.missing: dict[str, str] = {}  # scenario -> why it has no road

    def _layout(self, log: str, scenario: str):
        key = (log, scenario)
        if key not in self._layouts:
            from coopdrive.config import ConfigError, from_dict
            from coopdrive.scenario import ScenarioConfig
            from coopdrive.sim.roads import build_layout

            resolved = self._configs.get(log, {}).get(scenario, {}).get("scenario")
            if not isinstance(resolved, dict):
                self.missing[scenario] = f"{log}: the manifest has no simulator scenario config for {scenario!r}"
                self._layouts[key] = None
            else:
                # only what the road and its static obstacles are made of: a log written by an
                # older version keeps its road even where it spells another section (its
                # tracker backend, say) in a way this version no longer takes
                road = {k: resolved[k] for k in ROAD_SECTIONS if k in resolved}
                try:
                    cfg = from_dict(ScenarioConfig, road, source=f"{log}/manifest.json configs.{scenario}")
                except ConfigError as e:
                    self.missing[scenario] = str(e)
                    self._layouts[key] = None
                else:
                    self._layouts[key] = (cfg, build_layout(cfg.world))
        return self._layouts[key]

    def scene(self, extras: dict, plan_pose: str = "pose_true") -> Scene | None:
        """The PDMS scene of a row, or None when its scenario has no road."""
        from coopdrive.environment.seeds import world_seed
        from coopdrive.metrics.road_area import road_area_of
        from coopdrive.sim.world import episode_occluders

        found = self._layout(extras["log"], extras["scenario"])
        if found is None:
            return None
        cfg, layout = found
        key = (extras["log"], extras["drivable_ref"])
        area = self._areas.get(key)
        if area is None:
            static = tuple(o.polygon for o in episode_occluders(cfg, world_seed(extras["seed"])))
            area = road_area_of(layout, static)
            self._areas[key] = area
        pose = np.asarray(extras[plan_pose], np.float64)
        from coopdrive.geometry import world_to_frame

        return Scene(pose=pose, speed_mps=float(extras["speed_mps"]), ego_size=np.asarray(extras["ego_size"], np.float64),
                     route=world_to_frame(np.asarray(extras["route"], np.float64), pose[:2], float(pose[2])),
                     agents=agent_timeline(extras["future_boxes"], pose), road=area,
                     speed_limit_mps=float(cfg.world.speed_limit_mps))


# --------------------------------------------------------------------------- evaluation
def _as_plans(out: Any, n: int) -> np.ndarray:
    a = out.detach().cpu().numpy() if isinstance(out, torch.Tensor) else np.asarray(out)
    if a.shape != (n, PLAN_STEPS, 2):
        raise ValueError(f"the planner returned shape {tuple(a.shape)}, expected ({n}, {PLAN_STEPS}, 2) "
                         "step-wise displacements [m]")
    if not np.isfinite(a).all():
        raise ValueError("the planner returned non-finite displacements")
    return a.astype(np.float32)


def score_rows(dataset: LogDataset, planner: Planner, *, batch_size: int = 32, seed: int = 0,
               with_pdms: bool = True, roads: Roads | None = None) -> dict[str, Any]:
    """Per-sample metrics of ``planner`` on every row of ``dataset`` (in order): L2
    (``l2``: {convention: (N, 3)}), collision (``collision``: {rule: (N, 3)},
    ``gt_steps``), PDMS and sub-scores ((N,) each, NaN where the row has no road), and
    the identifiers of each row. ``seed`` seeds the planner's generator."""
    roads = roads or Roads(dataset)
    generator = torch.Generator().manual_seed(seed)
    l2 = {k: [] for k in M.L2_CONVENTIONS}
    coll: dict[str, list] = {k: [] for k in (*M.SKIP_RULES, "gt_steps")}
    scores: dict[str, list] = {k: [] for k in ("pdms", *P.SUBSCORES, "progress_m", "reference_progress_m")}
    ids: list[dict] = []
    for start in range(0, len(dataset), batch_size):
        idx = range(start, min(start + batch_size, len(dataset)))
        batch = torch.utils.data.default_collate([dataset[i] for i in idx])
        extras = [dataset.extras(i) for i in idx]
        plans = _as_plans(planner(batch, extras, generator), len(extras))
        target = batch["disp"].numpy().astype(np.float64)
        valid = np.stack([e["target_valid"] for e in extras])
        for k, v in M.l2_per_sample(M.l2_errors(plans, target), valid).items():
            l2[k].append(v)
        plan_hits, target_hits = [], []
        for b, e in enumerate(extras):
            boxes = M.boxes_in_ego_frame(e["future_boxes"], e["pose_true"])
            plan_hits.append(M.collision_steps(plans[b], e["ego_size"], boxes))
            target_hits.append(M.collision_steps(target[b], e["ego_size"], boxes))
        for k, v in M.collision_per_sample(np.stack(plan_hits), np.stack(target_hits), valid).items():
            coll[k].append(v)
        scenes = [roads.scene(e) for e in extras] if with_pdms else [None] * len(extras)
        have = [b for b, s in enumerate(scenes) if s is not None]
        part = {k: np.full(len(extras), np.nan) for k in scores}
        if have:
            got = P.pdms(plans[have].astype(np.float64), [scenes[b] for b in have])
            for k in scores:
                part[k][have] = got[k]
        for k in scores:
            scores[k].append(part[k])
        ids += [{k: e[k] for k in ("scenario", "episode", "seed", "step", "agent")} for e in extras]
    cat = lambda parts, width: np.concatenate(parts) if parts else np.zeros((0,) + width)  # noqa: E731
    return {"l2": {k: cat(v, (3,)) for k, v in l2.items()},
            "collision": {k: cat(v, (6,) if k == "gt_steps" else (3,)) for k, v in coll.items()},
            **{k: cat(v, ()) for k, v in scores.items()}, "rows": ids, "no_road": dict(roads.missing)}


def _mean(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x, np.float64)
    m, lo, hi = bootstrap_interval(x[~np.isnan(x)])
    return {"mean": m, "low": lo, "high": hi, "n": int((~np.isnan(x)).sum())}


def summarise(per: dict[str, Any]) -> dict[str, Any]:
    """Means with bootstrap intervals (L2 per horizon, PDMS and sub-scores over the rows
    that have a road), collision rates with Wilson intervals, the skip counts."""
    out: dict[str, Any] = {"samples": len(per["rows"])}
    for conv, v in per["l2"].items():
        row = {f"{t:g}s": _mean(v[:, j]) for j, t in enumerate(M.HORIZONS_S)}
        row["avg"] = float(np.mean([row[f"{t:g}s"]["mean"] for t in M.HORIZONS_S]))
        out[f"l2_{conv}"] = row
    coll: dict[str, Any] = {}
    for rule in M.SKIP_RULES:
        hits = per["collision"][rule]
        n = len(hits)
        row = {}
        for j, t in enumerate(M.HORIZONS_S):
            k = int(hits[:, j].sum())
            lo, hi = wilson(k, n)
            row[f"{t:g}s"] = {"rate": k / n if n else math.nan, "count": k, "low": lo, "high": hi}
        row["avg"] = float(np.mean([row[f"{t:g}s"]["rate"] for t in M.HORIZONS_S]))
        coll[rule] = row
    gt = per["collision"]["gt_steps"]
    coll["skip-gt"].update(skipped_steps=int(gt.sum()), skipped_samples=int(gt.any(axis=1).sum()))
    out["collision"] = coll
    for k in ("pdms", *P.SUBSCORES):
        out[k] = _mean(per[k])
    out["pdms_unavailable"] = per["no_road"]
    return out


def evaluate_open_loop(dataset: LogDataset, planner: Planner, name: str, *, batch_size: int = 32,
                       seeds: Sequence[int] = (0,), with_pdms: bool = True) -> dict[str, Any]:
    """One summary row for ``planner`` (called ``name``): the summary of the first seed,
    and with several ``seeds`` (sampling seeds of a stochastic planner) ``over_seeds``:
    mean and standard deviation across seeds of each headline figure."""
    roads = Roads(dataset)
    runs = [summarise(score_rows(dataset, planner, batch_size=batch_size, seed=s, with_pdms=with_pdms, roads=roads))
            for s in seeds]
    row = {"ego": name, **runs[0], "seeds": list(seeds), "conventions": CONVENTIONS}
    if len(runs) > 1:
        row["over_seeds"] = {key: {"mean": float(np.mean(v)), "std": float(np.std(v, ddof=1))}
                             for key, v in _headline_values(runs).items()}
    return row


def headline(summary: dict) -> dict[str, float]:
    """The table's figures of one summary: L2 (both conventions) at 1/2/3 s and avg,
    collision (skip-gt) at 1/2/3 s [%], PDMS and sub-scores."""
    out = {}
    for conv in M.L2_CONVENTIONS:
        for t in M.HORIZONS_S:
            out[f"l2_{conv}_{t:g}s"] = summary[f"l2_{conv}"][f"{t:g}s"]["mean"]
        out[f"l2_{conv}_avg"] = summary[f"l2_{conv}"]["avg"]
    for t in M.HORIZONS_S:
        out[f"collision_{t:g}s"] = 100 * summary["collision"]["skip-gt"][f"{t:g}s"]["rate"]
    for k in ("pdms", *P.SUBSCORES):
        out[k] = summary[k]["mean"]
    return out


def _headline_values(runs: list[dict]) -> dict[str, list[float]]:
    heads = [headline(r) for r in runs]
    return {k: [h[k] for h in heads] for k in heads[0]}


def open_loop_planner(name: str, checkpoint: str | None = None, steps: int = SAMPLE_STEPS,
                      device: str = "cpu") -> tuple[Planner, dict[str, Any]]:
    """A built-in planner by name (:data:`BUILT_IN`) and the ``LogDataset`` options it
    reads its rows with: a checkpoint's own inputs (its MAP and odometry options, the V2X
    objects or not, its frozen backbone's features, computed once per log)."""
    if name not in CHECKPOINT_PLANNERS:
        return PLANNERS[name], {}
    planner, model = checkpoint_planner(checkpoint, steps=steps, device=device)
    options = {"use_map": bool(model.cfg.use_map), "ego_status": bool(model.cfg.ego_status),
               "features": model.context.visual.backbone}
    if not CHECKPOINT_PLANNERS[name]:
        options["v2x"] = False
    return planner, options


# --------------------------------------------------------------------------- the command
TABLE_COLUMNS = ("ego", "L2 1s", "2s", "3s", "avg", "L2 1s", "2s", "3s", "avg", "col% 1s", "2s", "3s",
                 "PDMS", "NC", "DAC", "EP", "TTC", "C")


def format_table(rows: list[dict], header: str) -> str:
    """The open-loop table: L2 in both conventions, collision (skip-gt), PDMS and its
    sub-scores; with several sampling seeds each figure is mean +- std over them."""
    body = []
    for r in rows:
        head = headline(r)
        spread = r.get("over_seeds")

        def cell(key: str, digits: int = 2, head: dict = head, spread: dict | None = spread) -> str:
            if spread:
                return f"{spread[key]['mean']:.{digits}f}+-{spread[key]['std']:.{digits}f}"
            return "-" if math.isnan(head[key]) else f"{head[key]:.{digits}f}"

        cells = [r["ego"]]
        for conv in M.L2_CONVENTIONS:
            cells += [cell(f"l2_{conv}_{t:g}s") for t in M.HORIZONS_S] + [cell(f"l2_{conv}_avg")]
        cells += [cell(f"collision_{t:g}s") for t in M.HORIZONS_S]
        cells += [cell(k, 3) for k in ("pdms", *P.SUBSCORES)]
        body.append(cells)
    widths = [max(len(c), *(len(b[i]) for b in body)) for i, c in enumerate(TABLE_COLUMNS)]
    line = lambda cells: "  ".join(f"{c:<{w}}" for c, w in zip(cells, widths))  # noqa: E731
    l2u = sum(widths[1:5]) + 6
    l2v = sum(widths[5:9]) + 6
    groups = ("".ljust(widths[0]) + "  " + "L2 m, UniAD (point-wise)".ljust(l2u) + "  "
              + "L2 m, VAD (running mean)".ljust(l2v) + "  " + "collision %, skip-gt")
    out = [header, groups, line(TABLE_COLUMNS), line(["-" * w for w in widths]), *(line(b) for b in body), ""]
    first = rows[0]
    skip = first["collision"]["skip-gt"]
    out.append(f"  collision: ego box vs every road user (vehicles and VRUs); skip-gt skips steps where the log itself "
               f"collides ({skip['skipped_steps']} steps in {skip['skipped_samples']} samples); all steps counted: "
               + ", ".join(f"{100 * first['collision']['all'][f'{t:g}s']['rate']:.2f}" for t in M.HORIZONS_S)
               + f" % ({first['ego']})")
    out.append(f"  PDMS: {CONVENTIONS['pdms']}")
    if first["pdms_unavailable"]:
        out.append("  PDMS unavailable (no road layout): " + "; ".join(first["pdms_unavailable"].values()))
    if any("over_seeds" in r for r in rows):
        out.append(f"  +-: standard deviation over sampling seeds {first['seeds']}")
    return "\n".join(out)


def run_open_loop(args) -> int:
    """``coopdrive eval --log DIR ...``: one row per ``--ego`` planner (comma-separated)."""
    import json
    from pathlib import Path

    from coopdrive.cli_args import ArgumentValueError, expected
    from coopdrive.data.cli import dataset_kwargs

    names = list(args.ego)
    bad = [n for n in names if n not in BUILT_IN]
    if bad:
        raise ArgumentValueError("--ego", expected(bad[0], f"an open-loop planner ({', '.join(BUILT_IN)}) with --log"))
    if any(n in CHECKPOINT_PLANNERS for n in names) and not args.checkpoint:
        raise ArgumentValueError("--checkpoint", "--ego checkpoint needs --checkpoint PATH (an OmniV2X checkpoint folder)")
    if args.checkpoint and not (Path(args.checkpoint) / "config.json").exists() and not Path(args.checkpoint).is_dir():
        raise ArgumentValueError("--checkpoint", expected(args.checkpoint, "an OmniV2X checkpoint folder"))
    if not (Path(args.log) / "manifest.json").exists():
        raise ArgumentValueError("--log", expected(args.log, "a log folder with a manifest.json (coopdrive collect)"))
    kwargs = dataset_kwargs(args)
    rows = []
    for name in names:
        planner, options = open_loop_planner(name, args.checkpoint, args.sample_steps, args.device)
        dataset = LogDataset(args.log, split=args.split, **options, **kwargs)
        if len(dataset) == 0:
            raise ArgumentValueError("--split", f"the {args.split!r} split of {args.log} has no rows "
                                                f"({len(dataset.episodes)} episodes); try --split all")
        rows.append(evaluate_open_loop(dataset, planner, name, batch_size=args.batch_size,
                                       seeds=range(args.sample_seeds)) | {"dataset": dataset.describe()})
    d = rows[0]["dataset"]
    header = (f"open loop on {args.log}: split {args.split}, {d['episodes']} episodes, {d['samples']} samples"
              f"{', V2X replayed' if d['replay'] else ''}; means over samples")
    print(format_table(rows, header))
    if args.json:
        print(json.dumps({"command": "eval", "mode": "open-loop", "log": str(args.log), "split": args.split,
                          "rows": rows}, default=float))
    return 0

"""``coopdrive train``: a recipe's logs -> the OmniV2X planner, with optional DAgger rounds.

:func:`train_recipe` runs one :class:`~coopdrive.recipes.TrainRecipe` into ``out``:

1. **Logs.** Each ``[[data]]`` log is collected into ``logs_root/<scenario>__<ego>__<rsu>__seed<seed>``
   through the resumable collection (episodes already there are kept, a larger count
   extends the log).
2. **Planner.** Built from the recipe's preset and options, or initialised from
   ``--init`` (a run folder or a planner folder; modules the checkpoint lacks are
   initialised fresh and named). A fresh planner's target normaliser is fitted on the
   training split; a fine-tuned one keeps its checkpoint's (the same expert's motion).
3. **Training.** The frozen backbone's features are precomputed once per log (the
   feature cache), the splits are stacked in memory, and :func:`omniv2x.train.train`
   runs AdamW with warm-up + cosine, clipping and EMA, validating on the val split
   (open-loop L2 and collision, :mod:`coopdrive.metrics.planning`), with atomic
   checkpoints and bit-exact ``--resume``.
4. **DAgger** (``dagger.rounds``): each round measures the current planner closed loop
   (``dagger.eval_episodes`` episodes from ``dagger.eval_seed``), rolls it out for
   ``dagger.episodes`` episodes with the privileged expert labelling every visited state
   with its plan (a log under ``out/dagger/round-<r>``, the rows' ``target_disp`` being
   the expert's plan, the manifest's request tagged with the round), and trains
   ``dagger.steps`` more steps on all the data from the previous weights. The closed-
   loop figures per round go to ``out/dagger.json``.

The planner of the run is ``out/planner`` (the EMA weights), ready for the ``omniv2x``
ego policy: ``--ego-set params.checkpoint=out/planner``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any, Callable

import numpy as np

from coopdrive.config import ConfigError, jsonable
from coopdrive.recipes import LogSpec, TrainRecipe

PLANNER_DIR = "planner"
DAGGER_DIR = "dagger"
VAL_BATCH = 256  # rows per validation forward
VAL_STEPS = 10  # Euler steps of the validation plans: half the policy's 20, to keep validation cheap


def log_folder(spec: LogSpec, logs_root: str | Path) -> Path:
    """The log's folder: one per (scenario, ego preset, RSU preset, base seed), by the presets' one names."""
    from coopdrive.policies.registry import agent_preset

    return Path(logs_root) / f"{spec.scenario}__{agent_preset(spec.ego)}__{agent_preset(spec.rsu)}__seed{spec.seed}"


def ensure_logs(recipe: TrainRecipe, logs_root: str | Path, workers: int = 1, progress: bool = True,
                say: Callable[[str], None] = print) -> list[Path]:
    """Collect what is missing of each of the recipe's logs; their folders."""
    from coopdrive.data.collect import collect_agents
    from coopdrive.policies.registry import agent_preset

    folders = []
    for spec in recipe.data:
        folder = log_folder(spec, logs_root)
        result = collect_agents(folder, spec.scenario, agent_preset(spec.ego), agent_preset(spec.rsu), spec.episodes,
                                spec.seed, workers, progress=progress)
        if result.episodes_run:
            say(f"collected {result.episodes_run} episodes of {spec.scenario} into {folder} "
                f"({result.samples_per_s:.1f} samples/s)")
        folders.append(folder)
    return folders


def planner_path(path: str | Path) -> Path:
    """A run folder (holding ``planner/``) or a planner folder itself."""
    path = Path(path)
    return path / PLANNER_DIR if (path / PLANNER_DIR).is_dir() else path


def check_init(recipe: TrainRecipe, init: str | Path | None) -> None:
    """``--init`` as the recipe allows it, and pointing at a planner (before anything is collected)."""
    if recipe.init == "required" and init is None:
        raise ConfigError("this recipe fine-tunes a checkpoint: give --init RUN (e.g. --init runs/pretrain)")
    if recipe.init == "none" and init is not None:
        raise ConfigError("this recipe trains from scratch: --init is not allowed (use the finetune recipe)")
    if init is not None and not (planner_path(init) / "config.json").is_file():
        raise ConfigError(f"--init {init}: no planner there (expected {planner_path(init)}/config.json)")


def build_model(recipe: TrainRecipe, init: str | Path | None, say: Callable[[str], None] = print):
    """The planner the recipe trains: fresh, or initialised from ``init``."""
    import omniv2x
    from omniv2x.checkpoint import init_from_checkpoint

    check_init(recipe, init)
    p = recipe.planner
    model = omniv2x.build_planner(p.preset, kind=p.kind, use_map=p.map, ego_status=p.ego_status)
    if init is not None:
        report = init_from_checkpoint(model, planner_path(init))
        say(f"initialised from {planner_path(init)}: {len(report.loaded)} tensors loaded"
            + (f"; fresh: {', '.join(report.fresh)}" if report.fresh else ""))
    return model


def open_split(folders: list[Path], split: str, recipe: TrainRecipe, model, fraction: float = 1.0):
    from coopdrive.data import LogDataset

    p = recipe.planner
    return LogDataset(folders, split=split, fraction=fraction, split_seed=recipe.split_seed, v2x=p.v2x,
                      use_map=p.map, lane_points=model.cfg.lane_points, features=model.context.visual.backbone,
                      ego_status=p.ego_status)


def open_loop_validator(val, steps: int = VAL_STEPS, seed: int = 0) -> Callable[[Any], dict[str, float]]:
    """A ``validate(model)`` for :func:`omniv2x.train.train`: point-wise (UniAD) L2 and
    open-loop collision (UniV2X's skip rule) at 1/2/3 s of one seeded plan per row of ``val``."""
    import torch

    from coopdrive.metrics.planning import (boxes_in_ego_frame, collision_per_sample, collision_steps, l2_errors,
                                            l2_per_sample, summarise_collisions, summarise_l2)
    from omniv2x.train import stack_samples

    data = stack_samples(val)
    extras = [val.extras(i) for i in range(len(val))]
    boxes = [boxes_in_ego_frame(e["future_boxes"], e["pose_true"]) for e in extras]
    target = data["disp"].numpy()
    valid = np.stack([e["target_valid"] for e in extras])
    target_hits = np.stack([collision_steps(target[i], e["ego_size"], b) for i, (e, b) in enumerate(zip(extras, boxes))])

    def validate(model) -> dict[str, float]:
        device = next(model.parameters()).device
        gen = torch.Generator(device=device).manual_seed(seed)
        plans = []
        with torch.no_grad():
            for lo in range(0, len(extras), VAL_BATCH):
                batch = {k: v[lo:lo + VAL_BATCH].to(device) for k, v in data.items() if k != "disp"}
                plans.append(model.sample(batch, steps=steps, generator=gen).cpu())
        plan = torch.cat(plans).numpy()
        l2 = summarise_l2(l2_per_sample(l2_errors(plan, target), valid))["uniad"]
        hits = np.stack([collision_steps(plan[i], e["ego_size"], b) for i, (e, b) in enumerate(zip(extras, boxes))])
        col = summarise_collisions(collision_per_sample(hits, target_hits, valid))["skip-gt"]
        return {**{f"l2_{t}": l2[t] for t in ("1s", "2s", "3s", "avg")},  # the loop adds "val_"
                **{f"col_{t}": col[t] for t in ("1s", "2s", "3s")}}

    return validate


def fit_and_train(model, recipe: TrainRecipe, folders: list[Path], out: Path, cfg, *, fit_normalizer: bool,
                  resume: bool, progress: bool, say: Callable[[str], None] = print) -> dict:
    """Stack the splits, fit the normaliser if asked, train; the training summary."""
    from omniv2x.train import stack_samples, train

    train_set = open_split(folders, "train", recipe, model, recipe.fraction)
    val_set = open_split(folders, "val", recipe, model)
    say(f"training on {len(train_set)} samples of {len(train_set.episodes)} episodes, "
        f"validating on {len(val_set)} ({train_set.dropped_incomplete} rows without a full 3 s future left out)")
    data = stack_samples(train_set)
    if fit_normalizer:
        model.fit_normalizer(data["disp"])
    validate = open_loop_validator(val_set) if len(val_set) else None
    result = train(model, data, cfg, out, validate=validate, resume=resume, progress=progress)
    return {"samples": len(train_set), "episodes": len(train_set.episodes), "val_samples": len(val_set),
            "steps": result.steps, "metrics": result.metrics}


def train_config(recipe: TrainRecipe, device: str, **changes):
    from omniv2x.train import TrainConfig

    o = recipe.optim
    fields = dict(steps=o.steps, batch_size=o.batch_size, lr=o.lr, weight_decay=o.weight_decay,
                  warmup_steps=min(o.warmup_steps, max(o.steps // 10, 1)), min_lr_ratio=o.min_lr_ratio,
                  grad_clip=o.grad_clip, ema_decay=o.ema_decay, seed=o.seed, log_every=o.log_every,
                  val_every=o.val_every, checkpoint_every=o.checkpoint_every, device=device)
    fields.update(changes)
    return TrainConfig(**fields)


def closed_loop(scenario: str, rsu: str, planner_dir: Path, episodes: int, seed: int, v2x: bool = True) -> dict:
    """The planner driving ``episodes`` closed-loop episodes (seeds seed..): the summary's headline figures."""
    from coopdrive.eval import evaluate

    summary = evaluate(scenario, "omniv2x", rsu, episodes, seed, progress=False,
                       ego_overrides=(f"params.checkpoint={planner_dir}", f"params.v2x={str(v2x).lower()}"))
    return {"episodes": episodes, "seed": seed, "collision": summary["collision"]["rate"],
            "collision_ci": [summary["collision"]["low"], summary["collision"]["high"]],
            "route_completion": summary["route_completion"]["mean"], "arrived": summary["arrived"]["rate"]}


def dagger_round(recipe: TrainRecipe, r: int, out: Path, planner_dir: Path, workers: int, progress: bool) -> Path:
    """Roll the planner of ``planner_dir`` out, the expert labelling every visited state; the round's log."""
    from coopdrive.data.collect import collect
    from coopdrive.data.env_source import EnvEpisodeSource, env_source
    from coopdrive.data.sources import plan_specs
    from coopdrive.policies.registry import agent_preset

    d = recipe.dagger
    rsu = agent_preset(d.rsu)
    resolved = env_source(d.scenario, "omniv2x", rsu)
    ego_overrides = (f"params.checkpoint={planner_dir}", f"params.v2x={str(recipe.planner.v2x).lower()}")
    source = EnvEpisodeSource(d.scenario, "omniv2x", rsu, ego_overrides=ego_overrides, expert_labels=True)
    folder = out / DAGGER_DIR / f"round-{r}"
    specs = plan_specs(d.scenario, resolved.config, d.episodes, d.seed + r)
    request = {"scenario": d.scenario, "ego": "omniv2x", "rsu": rsu, "base_seed": d.seed + r, "workers": workers,
               "labels": "expert-plan", "dagger_round": r, "planner": str(planner_dir)}
    collect(folder, source, specs, workers, request=request, source_name="dagger",
            replay={d.scenario: resolved.replay} if resolved.replay else None, progress=progress)
    return folder


def train_recipe(recipe: TrainRecipe, out: str | Path, *, init: str | Path | None = None,
                 logs_root: str | Path = "logs", workers: int = 1, device: str = "auto", resume: bool = True,
                 progress: bool = True, say: Callable[[str], None] = print) -> dict:
    """Run ``recipe`` into ``out``; the run's summary (also written to ``out/run.json``)."""
    from omniv2x.checkpoint import init_from_checkpoint

    check_init(recipe, init)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folders = ensure_logs(recipe, logs_root, workers, progress, say)
    model = build_model(recipe, init, say)
    cfg = train_config(recipe, device)
    summary: dict[str, Any] = {"recipe": jsonable(dataclasses.asdict(recipe)),
                               "init": None if init is None else str(init),
                               "logs": [str(f) for f in folders], "out": str(out)}
    summary["train"] = fit_and_train(model, recipe, folders, out, cfg, fit_normalizer=init is None, resume=resume,
                                     progress=progress, say=say)
    d = recipe.dagger
    rounds = []
    current = out / PLANNER_DIR
    for r in range(1, d.rounds + 1):
        figures = {"round": r - 1}
        if d.eval_episodes:
            figures.update(closed_loop(d.scenario, d.rsu, current, d.eval_episodes, d.eval_seed, recipe.planner.v2x))
            say(f"DAgger round {r - 1}: closed loop {figures['collision']:.1%} collisions, "
                f"route completion {figures['route_completion']:.3f} over {d.eval_episodes} episodes")
        rounds.append(figures)
        folders.append(dagger_round(recipe, r, out, current, workers, progress))
        stage = out / DAGGER_DIR / f"train-{r}"
        init_from_checkpoint(model, current)
        cfg_r = train_config(recipe, device, steps=d.steps, lr=d.lr, seed=recipe.optim.seed + r)
        rounds[-1]["train"] = fit_and_train(model, recipe, folders, stage, cfg_r, fit_normalizer=False,
                                            resume=resume, progress=progress, say=say)
        current = stage / PLANNER_DIR
    if d.rounds:
        final = {"round": d.rounds}
        if d.eval_episodes:
            final.update(closed_loop(d.scenario, d.rsu, current, d.eval_episodes, d.eval_seed, recipe.planner.v2x))
            say(f"DAgger round {d.rounds}: closed loop {final['collision']:.1%} collisions, "
                f"route completion {final['route_completion']:.3f}")
        rounds.append(final)
        _replace_dir(current, out / PLANNER_DIR)
        (out / "dagger.json").write_text(json.dumps(jsonable(rounds), indent=1) + "\n")
        summary["dagger"] = rounds
    (out / "run.json").write_text(json.dumps(jsonable(summary), indent=1) + "\n")
    return summary


def _replace_dir(src: Path, dst: Path) -> None:
    """Copy ``src`` over ``dst``: a copy beside it, then two renames (a reader never sees half a planner)."""
    tmp = dst.with_name(dst.name + ".new")
    if tmp.exists():
        shutil.rmtree(tmp)
    shutil.copytree(src, tmp)
    old = dst.with_name(dst.name + ".old")
    if dst.exists():
        dst.rename(old)
    tmp.rename(dst)
    if old.exists():
        shutil.rmtree(old)

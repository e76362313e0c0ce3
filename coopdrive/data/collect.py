"""Parallel, resumable collection of episodes into Parquet shards with a manifest.

    result = collect("logs/S", source, plan_specs("S", config, 100, base_seed=0), workers=4)

Layout and determinism: episode e of scenario S goes to the shard of group
``e // shard_episodes``; each shard is one task, run by whichever worker is free. A
shard's rows depend only on its specs, so the same specs give the same shards, byte
for byte, whatever the number of workers or the order they finish in.

Resume: only the parent writes ``manifest.json``, after a shard has been renamed into
place. A rerun into the same folder (the default) skips every episode of a listed
shard and redoes the rest; a kill -9 loses at most the shards in flight. A listed shard
that is missing or whose size differs from the manifest's (and with ``verify=True``,
whose sha256 differs) is taken off the manifest and deleted, and its episodes are
collected again (``CollectResult.shards_redone`` names them). A rerun must
match what was collected (configs, replay context, seeds, shard size, camera shape);
``overwrite=True`` starts over instead. More episodes than before extend the log.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import queue
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from coopdrive.data import schema as S
from coopdrive.data.atomic import remove_stale_temps
from coopdrive.data.manifest import MANIFEST_NAME, Manifest, ManifestError
from coopdrive.data.shards import SHARDS_DIR, SUFFIX, CorruptShardError, check_shard, shard_name, shard_path
from coopdrive.data.sources import EpisodeSource, EpisodeSpec
from coopdrive.data.worker import ShardResult, init_worker, run_shard, warm_up

FEATURES_DIR = ".features"  # frozen-backbone feature caches (coopdrive.data.features)
DEFAULT_SHARD_EPISODES = 4  # episodes per shard: a few MB each, little lost on a kill


class CollectError(ValueError):
    """The collection cannot start as asked (folder, resume mismatch, bad specs)."""


@dataclass(frozen=True)
class CollectResult:
    out_dir: str
    episodes_total: int  # episodes in the log after this run
    episodes_skipped: int  # already in the log when this run started
    episodes_run: int  # collected by this run
    shards_written: int
    rows_written: int
    bytes_written: int
    seconds: float  # [s] wall time of this run
    source_s: float  # [s] summed over workers: time inside the episode source
    writer_s: float  # [s] summed over workers: time checking, finalising and writing rows
    shard_done_s: tuple[float, ...] = ()  # [s] since the start, when each shard was recorded
    shards_redone: tuple[tuple[str, str], ...] = ()  # (file, reason) of listed shards found bad on resume

    @property
    def samples_per_s(self) -> float:
        return self.rows_written / self.seconds if self.seconds > 0 else 0.0

    @property
    def writer_share(self) -> float:
        """Writer time / worker busy time (source + writer)."""
        busy = self.source_s + self.writer_s
        return self.writer_s / busy if busy > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["shard_done_s"] = list(self.shard_done_s)
        d["shards_redone"] = [{"file": f, "reason": r} for f, r in self.shards_redone]
        d.update(samples_per_s=self.samples_per_s, writer_share=self.writer_share)
        return d


# --------------------------------------------------------------------------- folder state
def clear_log(out: Path) -> None:
    """Remove what a collection wrote into ``out`` (manifest, shards, temps, caches), nothing else."""
    if not out.is_dir():
        return
    try:
        listed = [s.file for s in Manifest.load(out).shards]
    except ManifestError:
        listed = []
    for name in listed:
        shard_path(out, name).unlink(missing_ok=True)
    shards = out / SHARDS_DIR
    if shards.is_dir():
        for p in shards.glob(f"*-e[0-9]*-[0-9]*{SUFFIX}"):
            p.unlink(missing_ok=True)
        remove_stale_temps(shards)
        if not any(shards.iterdir()):
            shards.rmdir()
    remove_stale_temps(out)
    shutil.rmtree(out / FEATURES_DIR, ignore_errors=True)
    (out / MANIFEST_NAME).unlink(missing_ok=True)


def _diff_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            out += _diff_keys(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if a == b else [prefix or "<value>"]


def _as_json(value: Any) -> Any:
    """``value`` as it reads back from manifest.json (tuples become lists), for comparisons."""
    return json.loads(json.dumps(value))


def _check_resume(m: Manifest, out: Path, configs: dict, replay: dict, specs: Sequence[EpisodeSpec],
                  shard_episodes: int, camera_shape: tuple[int, ...]) -> None:
    hint = "; rerun with --overwrite to start over, or collect into another folder"
    where = str(out / MANIFEST_NAME)
    if m.camera_shape != tuple(camera_shape):
        raise CollectError(f"{where} has camera shape {list(m.camera_shape)}, this run {list(camera_shape)}{hint}")
    if m.request.get("shard_episodes", shard_episodes) != shard_episodes:
        raise CollectError(f"{where} uses --shard-episodes {m.request.get('shard_episodes')}, "
                           f"this run {shard_episodes}{hint}")
    for scenario, config in configs.items():
        if scenario in m.configs and m.configs[scenario] != config:
            keys = _diff_keys(m.configs[scenario], config)
            raise CollectError(f"{where} was collected with another config for scenario {scenario!r} "
                               f"(differs at {', '.join(keys[:5])}){hint}")
        if scenario in m.replay and scenario in replay and m.replay[scenario] != replay[scenario]:
            keys = _diff_keys(m.replay[scenario], replay[scenario])
            raise CollectError(f"{where} has another V2X replay context for {scenario!r} "
                               f"(differs at {', '.join(keys[:5])}){hint}")
    seeds = {(s.scenario, e): seed for s in m.shards for e, seed in zip(s.episodes, s.seeds)}
    for spec in specs:
        old = seeds.get((spec.scenario, spec.episode))
        if old is not None and old != spec.seed:
            raise CollectError(f"{where}: episode {spec.episode} of {spec.scenario!r} was collected with "
                               f"seed {old}, this run asks for {spec.seed} (another --seed?){hint}")


def _drop_bad_shards(m: Manifest, out: Path, verify: bool) -> list[tuple[str, str]]:
    """Take every listed shard that fails its check (presence and size; sha256 too with
    ``verify``) off ``m``, so that its episodes are collected again; return (file, reason)
    of each. The caller saves ``m``, then deletes the files."""
    bad: list[CorruptShardError] = []
    for record in m.shards:
        try:
            check_shard(out, record, camera_shape=m.camera_shape, digest=verify)
        except CorruptShardError as e:
            bad.append(e)
    names = {e.file for e in bad}
    m.shards = [s for s in m.shards if s.file not in names]
    return [(e.file, e.reason) for e in bad]


def _open_log(out: Path, overwrite: bool, request: dict, configs: dict, replay: dict, source_name: str,
              specs: Sequence[EpisodeSpec], shard_episodes: int, camera_shape: tuple[int, ...],
              verify: bool = False) -> tuple[Manifest, list[tuple[str, str]]]:
    if out.exists() and not out.is_dir():
        raise CollectError(f"--out {str(out)!r} is a file, not a folder")
    configs, replay = _as_json(configs), _as_json(replay)
    if overwrite:
        clear_log(out)
    out.mkdir(parents=True, exist_ok=True)
    if (out / MANIFEST_NAME).is_file():
        m = Manifest.load(out)
        _check_resume(m, out, configs, replay, specs, shard_episodes, camera_shape)
        redone = _drop_bad_shards(m, out, verify)
        m.configs.update(configs)
        m.replay.update(replay)
        m.request = {**m.request, **request, "episodes": max(int(m.request.get("episodes", 0)),
                                                             int(request.get("episodes", 0)))}
    else:
        foreign = [p.name for p in out.iterdir() if not p.name.startswith(".")]
        if foreign and not overwrite:  # --overwrite clears only what collect wrote and keeps the rest
            raise CollectError(f"--out {str(out)!r} is not empty and holds no {MANIFEST_NAME} "
                               f"(found {', '.join(sorted(foreign)[:3])}); choose an empty or new folder")
        m = Manifest(request=request, configs=dict(configs), replay=dict(replay), source=source_name,
                     shapes=S.shapes(camera_shape))
        redone = []
    (out / SHARDS_DIR).mkdir(exist_ok=True)
    remove_stale_temps(out)
    remove_stale_temps(out / SHARDS_DIR)  # shards in flight when a run was killed
    m.save(out)
    for file, _ in redone:  # only once the manifest no longer lists them: a kill here leaves unlisted files
        shard_path(out, file).unlink(missing_ok=True)
    return m, redone


def plan_tasks(specs: Sequence[EpisodeSpec], done: set[tuple[str, int]],
               shard_episodes: int) -> list[tuple[str, list[EpisodeSpec]]]:
    """(shard name, specs) of every shard still to write, in (scenario, episode) order."""
    groups: dict[tuple[str, int], list[EpisodeSpec]] = {}
    for spec in sorted(specs, key=lambda s: (s.scenario, s.episode)):
        if (spec.scenario, spec.episode) not in done:
            groups.setdefault((spec.scenario, spec.episode // shard_episodes), []).append(spec)
    return [(shard_name(g[0].scenario, g[0].episode, g[-1].episode), g) for g in groups.values()]


def _validate_specs(specs: Sequence[EpisodeSpec]) -> dict[str, dict]:
    if not specs:
        raise CollectError("no episodes to collect")
    seen: set[tuple[str, int]] = set()
    configs: dict[str, dict] = {}
    for spec in specs:
        if not isinstance(spec, EpisodeSpec):
            raise CollectError(f"specs must be EpisodeSpec, got {type(spec).__name__}")
        key = (spec.scenario, spec.episode)
        if key in seen:
            raise CollectError(f"episode {spec.episode} of {spec.scenario!r} is listed twice")
        seen.add(key)
        if configs.setdefault(spec.scenario, spec.config) != spec.config:
            raise CollectError(f"the specs of scenario {spec.scenario!r} carry different configs; "
                               "one log folder holds one config per scenario")
    return configs


# --------------------------------------------------------------------------- the run
def collect(out_dir: str | os.PathLike, source: EpisodeSource, specs: Sequence[EpisodeSpec],
            workers: int = 1, *, shard_episodes: int = DEFAULT_SHARD_EPISODES, overwrite: bool = False,
            request: dict | None = None, replay: dict[str, dict] | None = None, source_name: str = "",
            camera_shape: tuple[int, ...] = S.CAMERA_SHAPE, progress: bool = True,
            verify: bool = False) -> CollectResult:
    """Collect ``specs`` into the log folder ``out_dir`` with ``workers`` processes.

    ``request``: what the user asked (scenario, ego, rsu, base seed, ...), kept in the
    manifest. ``replay``: scenario -> ReplayContext dict, for offline V2X replay.
    ``progress``: a tqdm bar over episodes with samples/s on stderr. ``verify``: on
    resume, check every listed shard's sha256 too, not only its presence and size.
    """
    if workers < 1:
        raise CollectError(f"workers={workers} must be >= 1")
    if shard_episodes < 1:
        raise CollectError(f"shard_episodes={shard_episodes} must be >= 1")
    out = Path(out_dir)
    configs = _validate_specs(specs)
    request = {**(request or {}), "episodes": int(max(s.episode for s in specs) + 1),
               "shard_episodes": shard_episodes}
    m, redone = _open_log(out, overwrite, request, configs, replay or {}, source_name, specs, shard_episodes,
                          tuple(camera_shape), verify)
    done = m.done_episodes()
    tasks = plan_tasks(specs, done, shard_episodes)
    skipped = sum(1 for s in specs if (s.scenario, s.episode) in done)
    bar = _progress_bar(len(specs), skipped, progress)
    start = time.perf_counter()
    results: list[ShardResult] = []
    done_s: list[float] = []
    rows_seen = 0

    def on_episode(rows: int) -> None:
        nonlocal rows_seen
        rows_seen += rows
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{rows_seen / max(time.perf_counter() - start, 1e-9):.1f} samples/s")

    def on_shard(result: ShardResult) -> None:
        m.add(result.record)
        m.save(out)  # atomically: the shard is on disk (renamed) before it is listed
        results.append(result)
        done_s.append(time.perf_counter() - start)

    try:
        if workers == 1 or len(tasks) <= 1:
            _run_here(tasks, source, out, camera_shape, on_episode, on_shard)
        else:
            _run_pool(tasks, source, out, camera_shape, min(workers, len(tasks)), on_episode, on_shard)
    finally:
        if bar is not None:
            bar.close()
    return CollectResult(
        out_dir=str(out), episodes_total=len(m.done_episodes()), episodes_skipped=skipped,
        episodes_run=sum(len(r.record.episodes) for r in results), shards_written=len(results),
        rows_written=sum(r.record.rows for r in results), bytes_written=sum(r.record.bytes for r in results),
        seconds=time.perf_counter() - start, source_s=sum(r.source_s for r in results),
        writer_s=sum(r.writer_s for r in results), shard_done_s=tuple(done_s), shards_redone=tuple(redone))


def collect_agents(out_dir: str | os.PathLike, scenario: str, ego: str, rsu: str, episodes: int, seed: int = 0,
                   workers: int = 1, *, shard_episodes: int | None = None, overwrite: bool = False,
                   progress: bool = True, verify: bool = False) -> CollectResult:
    """``coopdrive collect``: episodes 0..episodes-1 of ``scenario`` with the ego and RSU
    presets (their one names, e.g. ``rsu-all``) from the registered episode source, into
    ``out_dir`` (resumed when it holds the same request)."""
    from coopdrive.data.sources import get_source, plan_specs

    resolved = get_source(scenario, ego, rsu)
    specs = plan_specs(scenario, resolved.config, episodes, seed)
    request = {"scenario": scenario, "ego": ego, "rsu": rsu, "base_seed": seed, "workers": workers}
    sizing = {} if shard_episodes is None else {"shard_episodes": shard_episodes}
    return collect(out_dir, resolved.source, specs, workers, **sizing, overwrite=overwrite, request=request,
                   source_name=resolved.name, replay={scenario: resolved.replay} if resolved.replay else None,
                   progress=progress, verify=verify)


def _progress_bar(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="ep", desc="collect", file=sys.stderr,
                dynamic_ncols=True, mininterval=0.5)


class _LocalProgress:
    def __init__(self, callback) -> None:
        self.callback = callback

    def put(self, item: tuple[str, int, int]) -> None:
        self.callback(item[2])


def _run_here(tasks, source, out, camera_shape, on_episode, on_shard) -> None:
    local = _LocalProgress(on_episode)
    if tasks:
        warm_up()
    for name, specs in tasks:
        on_shard(run_shard(source, specs, str(out), name, tuple(camera_shape), progress=local))


def _run_pool(tasks, source, out, camera_shape, workers, on_episode, on_shard) -> None:
    # spawn: no state inherited from the parent (torch, open files, threads), same on every OS
    ctx = mp.get_context("spawn")
    progress_q, stop = ctx.Queue(), ctx.Event()

    def drain() -> None:
        while True:
            try:
                item = progress_q.get_nowait()
            except queue.Empty:
                return
            on_episode(item[2])

    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=init_worker,
                                initargs=(progress_q, stop, os.getpid())) as pool:
        pending = {pool.submit(run_shard, source, specs, str(out), name, tuple(camera_shape)): name
                   for name, specs in tasks}
        try:
            while pending:
                finished, _ = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                drain()
                for future in sorted(finished, key=lambda f: pending[f]):
                    del pending[future]
                    on_shard(future.result())
            drain()
        except BaseException:
            stop.set()  # workers abandon their shard at the next step; nothing half-written is listed
            for future in pending:
                future.cancel()
            raise  # leaving the with-block waits for the workers to stop

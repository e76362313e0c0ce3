"""What one collection worker does: run a shard's episodes, finalise them, write the shard.

Runs in a worker process (started with 'spawn') or in the parent when there is one
worker. Progress goes to the parent through a queue after every episode; a shared stop
event lets the parent end the work early (an error elsewhere, Ctrl-C), checked between
steps. A worker whose parent died (kill -9) exits at its next check instead of writing
into a collection nobody records.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from coopdrive.data import schema as S
from coopdrive.data.manifest import ShardRecord
from coopdrive.data.rows import RowError, check_row, rows_to_table
from coopdrive.data.shards import write_shard
from coopdrive.data.sources import EpisodeSource, EpisodeSpec
from coopdrive.data.targets import LABEL_KEY, TRUTH_KEY, finalise_targets


class CollectionStopped(Exception):
    """The parent asked the workers to stop; the shard in flight is abandoned."""


@dataclass(frozen=True)
class ShardResult:
    record: ShardRecord
    source_s: float  # [s] spent inside the episode source
    writer_s: float  # [s] spent checking, finalising, converting, encoding, hashing, writing


# Per-process state set by init_worker (None in the parent's own loop).
_progress: Any = None
_stop: Any = None
_parent_pid: int | None = None


def warm_up() -> None:
    """Pay the writer's one-time costs at start-up rather than in the first shard.

    pyarrow imports pandas on its first ``pa.array`` call (about 0.3 s); a tiny table
    through the whole writer path does that and loads the Parquet and zstd code.
    """
    import pyarrow as pa

    from coopdrive.data.shards import encode_table

    encode_table(pa.table({"x": pa.array([0], type=pa.int8())}))


def init_worker(progress: Any, stop: Any, parent_pid: int) -> None:
    """Pool initializer: keep the queue and the event; leave Ctrl-C to the parent."""
    global _progress, _stop, _parent_pid
    _progress, _stop, _parent_pid = progress, stop, parent_pid
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import pyarrow as pa

    pa.set_cpu_count(1)  # one core per worker: W workers must not oversubscribe W cores
    warm_up()


def _should_stop(stop: Any) -> bool:
    if _parent_pid is not None and os.getppid() != _parent_pid:
        os._exit(1)  # orphaned: the parent was killed, nobody will record this shard
    return stop is not None and stop.is_set()


def _check_identity(row: dict[str, Any], spec: EpisodeSpec) -> None:
    for key, want in (("scenario", spec.scenario), ("seed", spec.seed), ("episode", spec.episode)):
        if row.get(key) != want:
            raise RowError(f"episode {spec.episode} of {spec.scenario!r}: a row has {key}={row.get(key)!r}, "
                           f"the spec says {want!r} (a source must copy the spec's identifiers)")


def run_episode(source: EpisodeSource, spec: EpisodeSpec, camera_shape: tuple[int, ...],
                stop: Any = None) -> tuple[list[dict[str, Any]], float, float]:
    """One episode's finalised rows, the seconds in the source and in the writer."""
    rows: list[dict[str, Any]] = []
    source_s = writer_s = 0.0
    t0 = time.perf_counter()
    for row in source(spec):
        t1 = time.perf_counter()
        source_s += t1 - t0
        check_row(row, camera_shape, final=False, extra=(TRUTH_KEY, LABEL_KEY))
        _check_identity(row, spec)
        rows.append(row)
        if _should_stop(stop):
            raise CollectionStopped()
        t0 = time.perf_counter()
        writer_s += t0 - t1
    source_s += time.perf_counter() - t0
    t1 = time.perf_counter()
    if not rows:
        raise RowError(f"episode {spec.episode} of {spec.scenario!r} produced no rows")
    final = finalise_targets(rows)
    return final, source_s, writer_s + time.perf_counter() - t1


def run_shard(source: EpisodeSource, specs: Sequence[EpisodeSpec], out_dir: str, name: str,
              camera_shape: tuple[int, ...] = S.CAMERA_SHAPE, progress: Any = None,
              stop: Any = None) -> ShardResult:
    """Run ``specs`` (one shard's episodes, ascending), write shard ``name``, return its record."""
    progress = progress if progress is not None else _progress
    stop = stop if stop is not None else _stop
    rows: list[dict[str, Any]] = []
    counts: list[int] = []
    source_s = writer_s = 0.0
    for spec in specs:
        episode_rows, s_s, w_s = run_episode(source, spec, camera_shape, stop)
        rows += episode_rows
        counts.append(len(episode_rows))
        source_s += s_s
        writer_s += w_s
        if progress is not None:
            progress.put((spec.scenario, spec.episode, len(episode_rows)))
    if _should_stop(stop):
        raise CollectionStopped()
    t0 = time.perf_counter()
    table = rows_to_table(rows, camera_shape)
    written = write_shard(Path(out_dir), name, table)
    writer_s += time.perf_counter() - t0
    record = ShardRecord(file=name, scenario=specs[0].scenario, episodes=[s.episode for s in specs],
                         seeds=[s.seed for s in specs], rows=len(rows), rows_per_episode=counts,
                         bytes=written.bytes, sha256=written.sha256)
    return ShardResult(record, source_s, writer_s)

"""A sweep's per-episode records on disk, in Parquet, kept across runs.

Layout under the sweep folder::

    records/<cell key>/part-<first seed>-<last seed>.parquet

Each part holds the episodes of one task of one cell, written atomically once they are
all done (:mod:`coopdrive.data.atomic`): a killed sweep leaves whole parts and no
partial one, and a rerun skips every (cell, seed) already on disk. Rows are flat:

- one row per episode with ``ego = "all"``: the episode record of
  :func:`coopdrive.eval.run_episode` (any-ego flags, means over egos, counts summed),
  with its per-RSU dicts as ``bytes_per_s.rsu_0``-style columns;
- one row per ego with ``ego = "ego_0"`` ...: that ego's own record;

each with the cell's ``cell``, ``scenario``, ``ego_policy``, ``rsu``, ``axis``, ``value``
and the episode's ``seed``. ``pyarrow.parquet.read_table`` reads a part (or a cell's
folder) as is.
"""

from __future__ import annotations

import io
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from coopdrive.data.atomic import atomic_write_bytes, remove_stale_temps
from coopdrive.sweep.cells import Cell

EPISODE_ROW = "all"  # the ``ego`` of an episode's own row
_SEP = "."  # nested keys of a record, flattened: bytes_per_s.rsu_0


class StoreError(ValueError):
    """A records file that cannot be read; the message names it and what to do."""


def _flat(prefix: str, value, out: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flat(f"{prefix}{_SEP}{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def rows_of(cell: Cell, record: dict) -> list[dict]:
    """The flat rows of one episode record: its episode row, then one per ego."""
    tag = {"cell": cell.key, "scenario": cell.scenario, "ego_policy": cell.ego, "rsu": cell.rsu,
           "axis": cell.axis, "value": float(cell.value), "seed": int(record["seed"])}
    episode: dict = {}
    _flat("", {k: v for k, v in record.items() if k != "egos"}, episode)
    rows = [{**tag, "ego": EPISODE_ROW, **episode}]
    for name, per in record.get("egos", {}).items():
        flat: dict = {}
        _flat("", per, flat)
        rows.append({**tag, "ego": name, **flat, "seed": int(record["seed"])})
    return rows


def _nested(row: dict, skip: set[str]) -> dict:
    out: dict = {}
    for key, v in row.items():
        if key in skip or v is None:
            continue
        *path, last = key.split(_SEP)
        node = out
        for p in path:
            node = node.setdefault(p, {})
        node[last] = v
    return out


_TAGS = {"cell", "scenario", "ego_policy", "rsu", "axis", "value", "ego"}


class SweepStore:
    """The records of one sweep folder."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.records_dir = self.folder / "records"

    def cell_dir(self, cell: Cell) -> Path:
        return self.records_dir / cell.key

    def parts(self, cell: Cell) -> list[Path]:
        d = self.cell_dir(cell)
        return sorted(d.glob("part-*.parquet")) if d.is_dir() else []

    def _read(self, path: Path) -> pa.Table:
        try:
            return pq.read_table(path)
        except (pa.ArrowException, OSError) as e:
            raise StoreError(f"{path}: not a readable Parquet records file ({e}); delete it and rerun the sweep "
                             "to run its episodes again") from None

    def rows(self, cell: Cell) -> list[dict]:
        """Every row of the cell, each episode once (the first part holding it wins)."""
        out, seen = [], set()
        for path in self.parts(cell):
            part_seeds = set()
            for row in self._read(path).to_pylist():
                if row["seed"] in seen:
                    continue
                part_seeds.add(row["seed"])
                out.append(row)
            seen |= part_seeds
        return out

    def done_seeds(self, cell: Cell) -> set[int]:
        seeds: set[int] = set()
        for path in self.parts(cell):
            seeds.update(self._read(path).column("seed").to_pylist())
        return seeds

    def write(self, cell: Cell, records: list[dict]) -> Path:
        """Write one part of the cell's episode records (atomically); its path."""
        if not records:
            raise ValueError("no records to write")
        seeds = sorted(int(r["seed"]) for r in records)
        rows = [row for r in sorted(records, key=lambda r: r["seed"]) for row in rows_of(cell, r)]
        d = self.cell_dir(cell)
        d.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(d)
        buf = io.BytesIO()
        columns = list(dict.fromkeys(k for row in rows for k in row))  # from_pylist reads keys off row 0 only
        pq.write_table(pa.Table.from_pylist([{k: row.get(k) for k in columns} for row in rows]), buf)
        path = d / f"part-{seeds[0]:06d}-{seeds[-1]:06d}.parquet"
        atomic_write_bytes(path, buf.getvalue())
        return path

    def episodes(self, cell: Cell, seeds=None) -> list[dict]:
        """The cell's episode records in seed order (only ``seeds`` if given), as
        :func:`coopdrive.eval.run_episode` returned them: per-RSU dicts and ``egos``."""
        wanted = None if seeds is None else set(seeds)
        eps: dict[int, dict] = {}
        egos: dict[int, dict] = {}
        for row in self.rows(cell):
            s = row["seed"]
            if wanted is not None and s not in wanted:
                continue
            if row["ego"] == EPISODE_ROW:
                eps[s] = _nested(row, _TAGS)
            else:
                egos.setdefault(s, {})[row["ego"]] = _nested(row, _TAGS | {"seed"})
        for s, rec in eps.items():
            rec["egos"] = egos.get(s, {})
        return [eps[s] for s in sorted(eps)]

"""The log's ``manifest.json``: what was collected, how, and the checksum of every shard.

Only the collecting parent process writes it, atomically, after each shard has been
renamed into place; so a shard listed here is complete and a shard in flight is not
listed (a resumed run redoes it). Layout::

    {"format": "coopdrive-log", "schema_version": 1,
     "package": {"name": "coopdrive", "version": "0.1.0"},
     "created_utc": "...", "updated_utc": "...",
     "source": "<source name>",
     "request": {"scenario", "ego", "rsu", "base_seed", "episodes", "shard_episodes", ...},
     "configs": {"<scenario>": {<resolved presets>}},
     "replay": {"<scenario>": {<ReplayContext: geo origin, RSU sites, link, SDSM, tokens>}},
     "shapes": {"camera": [2, 3, 64, 192], ...}, "camera_dtype": "uint8",
     "shards": [{"file", "scenario", "episodes", "seeds", "rows", "rows_per_episode",
                 "bytes", "sha256"}, ...],
     "totals": {"shards", "episodes", "rows", "bytes"}}
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from coopdrive.version import __version__
from coopdrive.data import schema as S
from coopdrive.data.atomic import atomic_write_text

MANIFEST_NAME = "manifest.json"
FORMAT = "coopdrive-log"


class ManifestError(ValueError):
    """A folder is not a readable coopdrive log (no manifest, bad JSON, unknown version)."""


@dataclass(frozen=True)
class ShardRecord:
    """One complete shard."""

    file: str  # file name inside the log folder
    scenario: str  # scenario of every row in the shard
    episodes: list[int]  # episode indices, ascending
    seeds: list[int]  # the seed of each episode, same order
    rows: int  # rows in the shard
    rows_per_episode: list[int]  # rows of each episode, same order
    bytes: int  # file size
    sha256: str  # hex sha256 of the file

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ShardRecord":
        try:
            return cls(**{k: d[k] for k in cls.__dataclass_fields__})
        except KeyError as e:
            raise ManifestError(f"shard record {d.get('file', '?')!r} lacks {e}") from None


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


@dataclass
class Manifest:
    """In-memory manifest; :meth:`save` writes it atomically."""

    request: dict[str, Any]
    configs: dict[str, dict]
    source: str = ""
    replay: dict[str, dict] = field(default_factory=dict)  # scenario -> ReplayContext.to_dict()
    shapes: dict[str, list[int]] = field(default_factory=S.shapes)
    shards: list[ShardRecord] = field(default_factory=list)
    schema_version: int = S.SCHEMA_VERSION
    package_version: str = __version__
    created_utc: str = field(default_factory=_now)

    # ----------------------------------------------------------------- queries
    def done_episodes(self) -> set[tuple[str, int]]:
        """(scenario, episode) of every episode in a listed shard."""
        return {(s.scenario, e) for s in self.shards for e in s.episodes}

    @property
    def camera_shape(self) -> tuple[int, ...]:
        return tuple(self.shapes["camera"])

    def totals(self) -> dict[str, int]:
        return {"shards": len(self.shards), "episodes": sum(len(s.episodes) for s in self.shards),
                "rows": sum(s.rows for s in self.shards), "bytes": sum(s.bytes for s in self.shards)}

    def add(self, record: ShardRecord) -> None:
        """Add (or replace, by file name) a shard and keep shards ordered by first episode."""
        self.shards = [s for s in self.shards if s.file != record.file] + [record]
        self.shards.sort(key=lambda s: (s.scenario, s.episodes[0]))

    # ----------------------------------------------------------------- I/O
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT, "schema_version": self.schema_version,
            "package": {"name": "coopdrive", "version": self.package_version},
            "created_utc": self.created_utc, "updated_utc": _now(), "source": self.source,
            "request": self.request, "configs": self.configs, "replay": self.replay,
            "shapes": self.shapes, "camera_dtype": "uint8", "camera_layout": "T, C, H, W",
            "shards": [asdict(s) for s in self.shards], "totals": self.totals(),
        }

    def save(self, folder: Path) -> None:
        atomic_write_text(Path(folder) / MANIFEST_NAME, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, folder: Path) -> "Manifest":
        path = Path(folder) / MANIFEST_NAME
        if not Path(folder).is_dir():
            raise ManifestError(f"log folder {str(folder)!r} does not exist")
        if not path.is_file():
            raise ManifestError(f"{str(folder)!r} is not a coopdrive log: it has no {MANIFEST_NAME}")
        try:
            d = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ManifestError(f"{path}: not valid JSON ({e})") from None
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ManifestError(f"{path}: format is {d.get('format') if isinstance(d, dict) else None!r}, "
                                f"expected {FORMAT!r}")
        version = d.get("schema_version")
        if version != S.SCHEMA_VERSION:
            raise ManifestError(f"{path}: schema_version={version!r}; this coopdrive reads version "
                                f"{S.SCHEMA_VERSION} (recollect, or read it with the coopdrive that wrote it, "
                                f"{d.get('package', {}).get('version', '?')})")
        return cls(request=d.get("request", {}), configs=d.get("configs", {}), source=d.get("source", ""),
                   replay=d.get("replay", {}),
                   shapes=d.get("shapes", S.shapes()),
                   shards=[ShardRecord.from_dict(s) for s in d.get("shards", [])],
                   schema_version=version, package_version=d.get("package", {}).get("version", "?"),
                   created_utc=d.get("created_utc", ""))


def load_manifest(folder: Path | str) -> Manifest:
    """The manifest of the log in ``folder`` (:class:`ManifestError` if there is none)."""
    return Manifest.load(Path(folder))

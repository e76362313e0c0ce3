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
import re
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
    """A folder is not a readable coopdrive log (no manifest, bad JSON, unknown version,
    a field of the wrong type or value)."""


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_count_list(value: Any) -> bool:
    """A list of non-negative ints (episode indices, seeds, row counts, shapes)."""
    return isinstance(value, list) and all(_is_int(v) and v >= 0 for v in value)


def _check_shard_record(path: Path, i: int, d: Any) -> None:
    """Raise ManifestError naming ``path`` and ``shards[i].<field>`` unless ``d`` is a
    shard record as :meth:`Manifest.to_dict` writes it."""
    where = f"{path}: shards[{i}]"
    if not isinstance(d, dict):
        raise ManifestError(f"{where} must be an object, not {type(d).__name__}")
    missing = [k for k in ShardRecord.__dataclass_fields__ if k not in d]
    if missing:
        raise ManifestError(f"{where} ({d.get('file', '?')!r}) lacks {', '.join(missing)}")
    file = d["file"]
    if not isinstance(file, str) or not file or "/" in file or "\\" in file or file in (".", ".."):
        raise ManifestError(f"{where}.file must be a plain file name inside shards/, not {file!r}")
    episodes = d["episodes"]
    checks = (  # in order: the later ones rely on the earlier (episodes is a list)
        ("scenario", lambda v: isinstance(v, str) and v != "", "a non-empty string"),
        ("episodes", lambda v: _is_count_list(v) and v and v == sorted(set(v)),
         "a non-empty ascending list of episode indices"),
        ("seeds", lambda v: _is_count_list(v) and len(v) == len(episodes),
         "a list of non-negative ints, one per episode"),
        ("rows", lambda v: _is_int(v) and v >= 0, "a non-negative int"),
        ("rows_per_episode", lambda v: _is_count_list(v) and len(v) == len(episodes) and sum(v) == d["rows"],
         "one row count per episode, summing to rows"),
        ("bytes", lambda v: _is_int(v) and v >= 0, "a non-negative int"),
        ("sha256", lambda v: isinstance(v, str) and _SHA256.fullmatch(v) is not None,
         "a string of 64 lowercase hex digits"),
    )
    for key, ok, allowed in checks:
        if not ok(d[key]):
            raise ManifestError(f"{where}.{key} ({file!r}) must be {allowed}, not {d[key]!r}"[:300])


def check_manifest_dict(path: Path, d: dict[str, Any]) -> None:
    """Raise ManifestError naming ``path`` and the field unless the parsed manifest has the
    structure :meth:`Manifest.to_dict` writes (so no reader trips over a wrong type later)."""
    for key, kind in (("request", dict), ("configs", dict), ("replay", dict), ("package", dict),
                      ("source", str), ("created_utc", str)):
        if key in d and not isinstance(d[key], kind):
            raise ManifestError(f"{path}: {key} must be a JSON {'object' if kind is dict else 'string'}, "
                                f"not {type(d[key]).__name__}")
    if "version" in d.get("package", {}) and not isinstance(d["package"]["version"], str):
        raise ManifestError(f"{path}: package.version must be a string, not {d['package']['version']!r}")
    for key in ("shapes", "shards"):
        if key not in d:
            raise ManifestError(f"{path} lacks {key!r}")
    shapes = d["shapes"]
    if not isinstance(shapes, dict) or not all(_is_count_list(v) for v in shapes.values()):
        raise ManifestError(f"{path}: shapes must map column names to lists of non-negative ints, not {shapes!r}"[:300])
    camera = shapes.get("camera")
    if camera is None or len(camera) != 4 or camera[:2] != list(S.CAMERA_SHAPE[:2]) or 0 in camera:
        raise ManifestError(f"{path}: shapes.camera must be [{S.CAMERA_SHAPE[0]}, {S.CAMERA_SHAPE[1]}, H, W] "
                            f"with H, W > 0, not {camera!r}")
    if not isinstance(d["shards"], list):
        raise ManifestError(f"{path}: shards must be a list of shard records, not {type(d['shards']).__name__}")
    files: set[str] = set()
    for i, record in enumerate(d["shards"]):
        _check_shard_record(path, i, record)
        if record["file"] in files:
            raise ManifestError(f"{path}: shards[{i}].file {record['file']!r} is listed twice")
        files.add(record["file"])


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
        """A record from its manifest entry, already checked by :func:`check_manifest_dict`."""
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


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
            package = d.get("package")
            written_by = package.get("version", "?") if isinstance(package, dict) else "?"
            raise ManifestError(f"{path}: schema_version={version!r}; this coopdrive reads version "
                                f"{S.SCHEMA_VERSION} (recollect, or read it with the coopdrive that wrote it, "
                                f"{written_by})")
        check_manifest_dict(path, d)
        return cls(request=d.get("request", {}), configs=d.get("configs", {}), source=d.get("source", ""),
                   replay=d.get("replay", {}),
                   shapes=d.get("shapes", S.shapes()),
                   shards=[ShardRecord.from_dict(s) for s in d.get("shards", [])],
                   schema_version=version, package_version=d.get("package", {}).get("version", "?"),
                   created_utc=d.get("created_utc", ""))


def load_manifest(folder: Path | str) -> Manifest:
    """The manifest of the log in ``folder`` (:class:`ManifestError` if there is none)."""
    return Manifest.load(Path(folder))

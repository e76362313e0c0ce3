"""Checking a log: every shard listed in the manifest against its size and sha256.

Used by ``coopdrive logs verify`` (every shard, deep: also parsed) and by
:class:`~coopdrive.data.dataset.LogDataset` on open (the shards it reads). A corrupt
shard is named with the reason; it is never read silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from coopdrive.data.manifest import Manifest, ShardRecord, load_manifest
from coopdrive.data.shards import SHARDS_DIR, SUFFIX, CorruptShardError, check_shard


@dataclass
class VerifyReport:
    folder: str
    checked: int = 0
    ok: list[str] = field(default_factory=list)
    corrupt: list[tuple[str, str]] = field(default_factory=list)  # (file, reason)
    unlisted: list[str] = field(default_factory=list)  # shard-like files the manifest does not list

    @property
    def passed(self) -> bool:
        return not self.corrupt

    def as_dict(self) -> dict:
        return {"folder": self.folder, "checked": self.checked, "ok": len(self.ok),
                "corrupt": [{"file": f, "reason": r} for f, r in self.corrupt],
                "unlisted": self.unlisted, "passed": self.passed}


def verify_shards(folder: Path, manifest: Manifest, records: Iterable[ShardRecord],
                  deep: bool = False) -> VerifyReport:
    report = VerifyReport(str(folder))
    for record in records:
        report.checked += 1
        try:
            check_shard(folder, record, deep=deep, camera_shape=manifest.camera_shape)
        except CorruptShardError as e:
            report.corrupt.append((e.file, e.reason))
        else:
            report.ok.append(record.file)
    return report


def verify_log(folder: str | Path, deep: bool = True) -> VerifyReport:
    """Check every shard of the log in ``folder``; also list Parquet files it does not know.

    An unlisted shard is what a kill leaves between a shard's rename and the manifest's
    update; the next collection run rewrites it, so it is reported, not an error.
    """
    folder = Path(folder)
    manifest = load_manifest(folder)
    report = verify_shards(folder, manifest, manifest.shards, deep=deep)
    listed = {s.file for s in manifest.shards}
    report.unlisted = sorted(p.name for p in (folder / SHARDS_DIR).glob(f"*{SUFFIX}") if p.name not in listed)
    return report

"""``LogDataset``: driving logs as the planner's tensor dicts, split by episode.

Each item is one row (one ego, one policy step) as the batch contract of
omniv2x/context.py wants it, batch dimension left to the DataLoader:

    camera           (T=2, 3, H, W) uint8      or camera_features (T, P, F) float (features=...)
    nav              () int64                  0 left, 1 straight, 2 right
    v2x, v2x_mask    (16, 13) float32, (16,) bool   only if the log has V2X (v2x=None) or v2x=True;
                                                    ego-only rows then get an all-False mask
    map, map_mask    (32, Np, 2) float32, (32,) bool  only with use_map=True; Np = lane_points or 20
    ego_status       (2,) float32              only with ego_status=True: [speed m/s, acceleration
                                               m/s^2] from speed_mps and the previous step's row
                                               (coopdrive/environment/ego_status.py)
    disp             (6, 2) float32            realised future step-wise displacements, ego frame

The tensors are built by :func:`coopdrive.planner_inputs.planner_inputs`, as the gym's
``omniv2x`` ego policy builds them from an observation. The V2X tokens pass through
the on-board unit's self-echo rule (:func:`coopdrive.v2x.tokens.tokens_as_received`)
on read, by ``self_echo`` ("drop", "keep"; default: the setting of the log's scenario,
"drop" for logs recorded before the setting existed): dropping is idempotent, so a log
recorded with "drop" reads the same, and one recorded with its echoes gets them dropped.

Rows whose 3 s future runs past the episode's end (``target_valid`` not all True) are
dropped: the planner's loss has no mask for them (``dropped_incomplete`` counts them).
Identifiers and metric references of an item (poses, route, future boxes, ...) come
from :meth:`LogDataset.extras`, outside the planner's dict.

Shards are checked against their sha256 before they are read; a corrupt one raises
:class:`~coopdrive.data.shards.CorruptShardError` naming it, or with ``skip_corrupt``
is left out and listed in ``skipped_shards``. The rows are held in memory (the camera
as views on Arrow buffers); about 75 KB per row with images, 25 KB with features.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from coopdrive.data import schema as S
from coopdrive.data.manifest import Manifest, ShardRecord, load_manifest
from coopdrive.data.replay import ReplayOptions, move_lanes, move_tokens, noisy_poses, replay_episode
from coopdrive.data.rows import camera_to_numpy, fixed_to_numpy, struct_list_to_numpy
from coopdrive.data.shards import CorruptShardError, check_camera_layout, check_shard, read_shard
from coopdrive.data.splits import DEFAULT_PROPORTIONS, select_episodes
from coopdrive.environment.ego_status import ego_status_of_rows
from coopdrive.planner_inputs import planner_inputs, resample_lanes
from coopdrive.v2x.config import TokenConfig
from coopdrive.v2x.tokens import tokens_as_received

__all__ = ["LogDataset", "resample_lanes"]

_EXTRA_COLUMNS = ("speed_mps", "ego_id", "ego_size", "route", "drivable_ref", "future_boxes")


@dataclass
class _Shard:
    """The columns of one shard the dataset reads, as numpy arrays over all its rows."""

    root: int  # index of the log folder
    record: ShardRecord
    ids: dict[str, np.ndarray]  # episode, seed, step, time_s (n,); agent as an object array
    nav: np.ndarray  # (n,) int8
    disp: np.ndarray  # (n, 6, 2) float32
    valid: np.ndarray  # (n, 6) bool
    pose_true: np.ndarray  # (n, 3)
    pose_gnss: np.ndarray  # (n, 3)
    v2x: np.ndarray  # (n, 16, 13) float32, zeros where has_v2x is False
    v2x_mask: np.ndarray  # (n, 16) bool
    has_v2x: np.ndarray  # (n,) bool
    ego_size: np.ndarray  # (n, 2) [m] length, width
    tokens: TokenConfig  # the token settings its self-echo rule is read with
    camera: np.ndarray | None  # (n, T, C, H, W) uint8, None when features are used
    lanes: np.ndarray | None  # (n, 32, 20, 2) float32 with use_map
    lane_mask: np.ndarray | None  # (n, 32) bool
    tracks: tuple | None  # struct_list_to_numpy of rsu_tracks, when the channel is replayed
    ego_status: np.ndarray | None = None  # (n, 2) float32 with ego_status=True


class LogDataset(Dataset):
    """A torch Dataset over one or more log folders (see the module docstring).

    ``split``: 'train', 'val', 'test' or 'all', assigned per episode by ``splits``
    (train, val, test shares) and ``split_seed``; ``fraction``: a seeded, nested subset
    of that split's episodes. Replay options (``budget_bytes_per_s``, ``latency_s``,
    ``object_dropout``, ``detection_noise_m``, ``localisation_noise`` = (m, rad)) rebuild
    the V2X tokens (and with localisation noise the MAP lanes) from the logged track
    lists and poses, seeded by ``seed`` (see coopdrive/data/replay.py). ``features``:
    a frozen backbone module; its feature cache is made if needed and ``camera_features``
    replaces ``camera``. ``ego_status``: add the ego's [speed, acceleration] (the env's
    ``observe_ego_status`` observation, computed from the shard's ``speed_mps`` over all its
    rows, so a row's predecessor counts even when it is not an item).
    ``self_echo``: "drop" or "keep" the ego's own echo among its V2X
    tokens (None: each log's scenario setting, "drop" if it has none).
    """

    def __init__(self, root: str | Path | Sequence[str | Path], split: str = "train", fraction: float = 1.0, *,
                 splits: Sequence[float] = DEFAULT_PROPORTIONS, split_seed: int = 0,
                 v2x: bool | None = None, use_map: bool = False, lane_points: int | None = None,
                 features: torch.nn.Module | None = None, feature_dtype: str = "float32",
                 budget_bytes_per_s: float | None = None, latency_s: float | None = None,
                 object_dropout: float = 0.0, detection_noise_m: float = 0.0,
                 localisation_noise: tuple[float, float] | None = None, seed: int = 0,
                 skip_corrupt: bool = False, ego_status: bool = False, self_echo: str | None = None) -> None:
        roots = [root] if isinstance(root, (str, Path)) else list(root)
        if not roots:
            raise ValueError("LogDataset needs at least one log folder")
        if lane_points is not None and lane_points < 2:
            raise ValueError(f"lane_points={lane_points!r} must be >= 2")
        if self_echo not in (None, "drop", "keep"):
            raise ValueError(f"self_echo={self_echo!r} is not allowed; expected 'drop', 'keep' or None "
                             "(the log's scenario setting)")
        self.self_echo = self_echo
        self.roots = [Path(r) for r in roots]
        self.split, self.fraction = split, fraction
        self.use_map, self.lane_points = use_map, lane_points
        self.ego_status = ego_status
        self.options = ReplayOptions(budget_bytes_per_s, latency_s, object_dropout, detection_noise_m,
                                     None if localisation_noise is None else tuple(localisation_noise), seed)
        self.manifests: list[Manifest] = [load_manifest(r) for r in self.roots]
        # the split of an episode depends on (scenario, episode, seed) only, not on the folder
        keys = sorted({(s.scenario, e, sd) for m in self.manifests for s in m.shards
                       for e, sd in zip(s.episodes, s.seeds)})
        chosen = set(select_episodes(keys, split, fraction, splits, split_seed))
        self.skipped_shards: list[tuple[str, str]] = []
        self._use_features = features is not None
        opened: list[tuple[_Shard, set[int]]] = []
        for i, m in enumerate(self.manifests):
            for record in m.shards:
                wanted = {e for e, sd in zip(record.episodes, record.seeds) if (record.scenario, e, sd) in chosen}
                if wanted:
                    shard = self._open_shard(i, m, record, skip_corrupt)
                    if shard is not None:
                        opened.append((shard, wanted))
        items, dropped = [], 0
        for si, (shard, wanted) in enumerate(opened):
            in_split = np.isin(shard.ids["episode"], sorted(wanted))
            complete = shard.valid.all(axis=1)
            dropped += int((in_split & ~complete).sum())
            items += [(si, r) for r in np.flatnonzero(in_split & complete)]
        self._shards = [shard for shard, _ in opened]
        self.features = None
        if features is not None:
            from coopdrive.data.features import precompute_features

            self.features = [precompute_features(r, features, dtype=feature_dtype, verify=False,  # checked above
                                                 records=[sh.record for sh in self._shards if sh.root == i])
                             for i, r in enumerate(self.roots)]
        self._items = np.array(items, dtype=np.int64).reshape(-1, 2)
        self.dropped_incomplete = dropped  # rows of the chosen episodes without a full 3 s future
        self.episodes = sorted((str(self.roots[sh.root]), sh.record.scenario, e)
                               for sh, wanted in opened for e in wanted)  # (log, scenario, episode)
        has_v2x = any(bool(sh.has_v2x.any()) for sh in self._shards)
        self.v2x = has_v2x if v2x is None else bool(v2x)
        self._replayed: dict[tuple[int, int], dict[int, tuple]] = {}
        self._extras: dict[int, dict[str, Any]] = {}

    # ----------------------------------------------------------------- loading
    def _open_shard(self, root: int, m: Manifest, record: ShardRecord, skip_corrupt: bool) -> _Shard | None:
        folder = self.roots[root]
        columns = ["episode", "seed", "step", "agent", "time_s", "nav", "target_disp", "target_valid",
                   "pose_true", "pose_gnss", "v2x_tokens", "v2x_mask", "ego_size"]
        if not self._use_features:
            columns.append("camera")
        if self.use_map:
            columns += ["map_lanes", "map_mask"]
        if self.options.reruns_channel:
            columns.append("rsu_tracks")
        if self.ego_status:
            columns.append("speed_mps")
        try:
            check_shard(folder, record, camera_shape=m.camera_shape)
            table = read_shard(folder, record, columns)
            check_camera_layout(record.file, table.schema, m.camera_shape)
            if table.num_rows != record.rows:
                raise CorruptShardError(record.file, f"{table.num_rows} rows, the manifest says {record.rows}")
        except CorruptShardError as e:
            if not skip_corrupt:
                raise CorruptShardError(e.file, f"{e.reason} (in {folder}; pass skip_corrupt=True / "
                                                f"--skip-corrupt to leave it out)") from None
            warnings.warn(f"skipping corrupt shard {folder / e.file}: {e.reason}", stacklevel=3)
            self.skipped_shards.append((str(folder / e.file), e.reason))
            return None
        v2x, has_v2x = fixed_to_numpy(table["v2x_tokens"], (S.V2X_TOKENS, S.V2X_TOKEN_DIM))
        v2x_mask, _ = fixed_to_numpy(table["v2x_mask"], (S.V2X_TOKENS,))
        lanes = lane_mask = None
        if self.use_map:
            lanes, _ = fixed_to_numpy(table["map_lanes"], (S.MAP_LANES, S.MAP_POINTS, 2))
            lane_mask, _ = fixed_to_numpy(table["map_mask"], (S.MAP_LANES,))
        ego_status = None
        if self.ego_status:
            try:
                ego_status = ego_status_of_rows(table["episode"].to_numpy(), table["agent"].to_pylist(),
                                                table["step"].to_numpy(), table["speed_mps"].to_numpy())
            except ValueError as e:
                raise ValueError(f"{folder / record.file}: {e}") from None
        return _Shard(
            root=root, record=record, ego_status=ego_status,
            ids={k: table[k].to_numpy() for k in ("episode", "seed", "step", "time_s")}
            | {"agent": np.array(table["agent"].to_pylist(), dtype=object)},
            nav=table["nav"].to_numpy(), disp=fixed_to_numpy(table["target_disp"], (S.PLAN_STEPS, 2))[0],
            valid=fixed_to_numpy(table["target_valid"], (S.PLAN_STEPS,))[0],
            pose_true=fixed_to_numpy(table["pose_true"], (S.POSE_DIM,))[0],
            pose_gnss=fixed_to_numpy(table["pose_gnss"], (S.POSE_DIM,))[0],
            v2x=v2x, v2x_mask=v2x_mask & has_v2x[:, None], has_v2x=has_v2x,
            ego_size=fixed_to_numpy(table["ego_size"], (2,))[0], tokens=self._token_config(m, record.scenario),
            camera=None if self._use_features else camera_to_numpy(table["camera"], m.camera_shape),
            lanes=lanes, lane_mask=lane_mask,
            tracks=struct_list_to_numpy(table["rsu_tracks"]) if self.options.reruns_channel else None)

    # ----------------------------------------------------------------- replay
    def _replay(self, si: int, row: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tokens, mask, pose) of a row under the replay options, computed per episode."""
        sh = self._shards[si]
        episode = int(sh.ids["episode"][row])
        cached = self._replayed.get((si, episode))
        if cached is None:
            rows = np.flatnonzero(sh.ids["episode"] == episode)
            seed = int(sh.ids["seed"][rows[0]])
            agents = [str(a) for a in sh.ids["agent"][rows]]
            poses = noisy_poses(self.options, seed, sh.ids["step"][rows], agents,
                                sh.pose_true[rows], sh.pose_gnss[rows])
            if self.options.reruns_channel:
                context = self._context(sh)
                offsets, members, valid = sh.tracks
                lists = [({k: v[offsets[r]:offsets[r + 1]] for k, v in members.items()} if valid[r] else None)
                         for r in rows]
                tokens, masks = replay_episode(context, self.options, seed, sh.ids["time_s"][rows],
                                               sh.ids["step"][rows], agents, sh.pose_true[rows], poses, lists)
            else:
                tokens = np.stack([move_tokens(sh.v2x[r], sh.v2x_mask[r], sh.pose_gnss[r], p)
                                   for r, p in zip(rows, poses)])
                masks = sh.v2x_mask[rows]
            cached = {int(r): (tokens[j], masks[j], poses[j]) for j, r in enumerate(rows)}
            self._replayed[(si, episode)] = cached
        return cached[row]

    def _token_config(self, m: Manifest, scenario: str) -> TokenConfig:
        """The token settings of ``scenario`` in the log ``m`` (defaults for a log without
        them), with the dataset's ``self_echo`` if it sets one."""
        logged = dict(m.replay.get(scenario, {}).get("tokens", {}))
        allowed = {k: v for k, v in logged.items() if k in ("self_echo", "self_echo_margin_m")}
        config = TokenConfig(**allowed)
        return config if self.self_echo is None else dataclasses.replace(config, self_echo=self.self_echo)

    def _context(self, sh: _Shard):
        from coopdrive.v2x.send_path import ReplayContext

        replay = self.manifests[sh.root].replay.get(sh.record.scenario)
        if replay is None:
            raise ValueError(f"{self.roots[sh.root]}: the manifest has no V2X replay context for scenario "
                             f"{sh.record.scenario!r} (the episode source must provide one); budget, latency, "
                             "dropout and detection noise cannot be re-applied")
        return ReplayContext.from_dict(replay)

    # ----------------------------------------------------------------- Dataset
    def __len__(self) -> int:
        return int(self._items.shape[0])

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        si, row = (int(v) for v in self._items[index])
        sh = self._shards[si]
        tokens, mask, pose = sh.v2x[row], sh.v2x_mask[row], sh.pose_gnss[row]
        if self.options.active:
            tokens, mask, pose = self._replay(si, row)  # ego-only rows stay without tokens
        tokens, mask = tokens_as_received(tokens, mask, *sh.ego_size[row], sh.tokens)
        lanes = lane_mask = None
        if self.use_map:
            lanes, lane_mask = sh.lanes[row], sh.lane_mask[row]
            if self.options.localisation_noise is not None:
                lanes = move_lanes(lanes, lane_mask, sh.pose_gnss[row], pose)
        out = planner_inputs(None if self.features is not None else sh.camera[row], int(sh.nav[row]),
                             v2x=tokens if self.v2x else None, v2x_mask=mask if self.v2x else None,
                             lanes=lanes, lane_mask=lane_mask, lane_points=self.lane_points,
                             ego_status=sh.ego_status[row] if self.ego_status else None)
        if self.features is not None:
            feats = self.features[sh.root].get(sh.record.file, row)
            out = {"camera_features": torch.from_numpy(np.array(feats)), **out}  # (T, P, F), copied off the memmap
        out["disp"] = torch.from_numpy(sh.disp[row].copy())  # (6, 2)
        return out

    # ----------------------------------------------------------------- beyond the planner
    def extras(self, index: int) -> dict[str, Any]:
        """Identifiers and metric references of item ``index`` (numpy arrays, world frame)."""
        si, row = (int(v) for v in self._items[index])
        sh = self._shards[si]
        cols = self._extras.get(si)
        if cols is None:
            table = read_shard(self.roots[sh.root], sh.record, ("scenario",) + _EXTRA_COLUMNS)
            cols = {"scenario": table["scenario"].to_pylist(), "drivable_ref": table["drivable_ref"].to_pylist(),
                    "speed_mps": table["speed_mps"].to_numpy(), "ego_id": table["ego_id"].to_numpy(),
                    "ego_size": fixed_to_numpy(table["ego_size"], (2,))[0],
                    "route": fixed_to_numpy(table["route"], (S.ROUTE_AHEAD_POINTS, 2))[0],
                    "future_boxes": struct_list_to_numpy(table["future_boxes"])}
            self._extras[si] = cols
        offsets, members, _ = cols["future_boxes"]
        a, b = offsets[row], offsets[row + 1]
        pose = self._replay(si, row)[2] if self.options.active else sh.pose_gnss[row]
        return {
            "log": str(self.roots[sh.root]), "shard": sh.record.file, "scenario": cols["scenario"][row],
            "seed": int(sh.ids["seed"][row]), "episode": int(sh.ids["episode"][row]),
            "step": int(sh.ids["step"][row]), "agent": str(sh.ids["agent"][row]),
            "time_s": float(sh.ids["time_s"][row]), "pose_true": sh.pose_true[row].copy(),
            "pose_gnss": sh.pose_gnss[row].copy(), "pose_used": np.array(pose, dtype=np.float64),
            "speed_mps": float(cols["speed_mps"][row]), "ego_id": int(cols["ego_id"][row]),
            "ego_size": cols["ego_size"][row].copy(), "route": cols["route"][row].copy(),
            "drivable_ref": cols["drivable_ref"][row], "target_valid": sh.valid[row].copy(),
            "future_boxes": {k: v[a:b].copy() for k, v in members.items()},
        }

    def describe(self) -> dict[str, Any]:
        """Counts for logs and reports."""
        return {"roots": [str(r) for r in self.roots], "split": self.split, "fraction": self.fraction,
                "episodes": len(self.episodes), "samples": len(self), "v2x": self.v2x, "map": self.use_map,
                "features": None if self.features is None else self.features[0].fingerprint[:16],
                "dropped_incomplete": self.dropped_incomplete, "skipped_shards": len(self.skipped_shards),
                "replay": self.options.active}

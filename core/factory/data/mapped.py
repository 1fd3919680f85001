"""A whole dataset folder opened without loading its motions into memory.

``load_dataset_dir`` materialises every shard and then joins them (a 36k-motion sit
split is 7.3 GB of float32 states, twice that while joining). Training only ever needs
a batch of rows at a time, so ``MappedDataset`` memory-maps each shard's ``states``
array straight out of its ``.npz`` (``InteractionShard.save`` writes the members
uncompressed, so the array's bytes lie contiguous in the file) and keeps only the small
arrays (offsets, object table, ...) in memory. The operating system's page cache does
the rest.

``MappedDataset`` has the attributes the trainers read from an ``InteractionShard``
(``states[rows]``, ``states[rows, frame]``, ``offsets``, ``object_index``,
``object_pose``, ``anchor_id``, ``object_points``, ``object_kind``, ``action``, ``fps``,
``len``), so ``conditions_from_shard`` and the training loops take either.
"""

from __future__ import annotations

import os
import struct
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.factory.data.shard import InteractionShard, dataset_files
from core.errors import MotionFormatError
from core.motion.pose_state import STATE_SIZE


def map_npz_member(path: str | os.PathLike, name: str) -> np.memmap:
    """Memory-map the array ``name`` of an uncompressed ``.npz`` (read only)."""
    path = os.fspath(path)
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo(name + ".npy")
        if info.compress_type != zipfile.ZIP_STORED:
            raise MotionFormatError(f"{path}: {name} is compressed; it cannot be memory-mapped")
        with open(path, "rb") as f:
            f.seek(info.header_offset)
            local = f.read(30)
            if local[:4] != b"PK\x03\x04":
                raise MotionFormatError(f"{path}: broken zip entry for {name}")
            name_len, extra_len = struct.unpack("<HH", local[26:30])
            start = info.header_offset + 30 + name_len + extra_len
            f.seek(start)
            version = np.lib.format.read_magic(f)
            shape, fortran, dtype = np.lib.format._read_array_header(f, version)
            data_offset = f.tell()
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, struct.error) as exc:
        raise MotionFormatError(f"cannot map {name} in dataset shard {path!r}: {exc}") from exc
    if fortran or dtype.hasobject:
        raise MotionFormatError(f"{path}: {name} must be a C-ordered plain array")
    return np.memmap(path, dtype=dtype, mode="r", offset=data_offset, shape=shape)


class ShardedStates:
    """(N, F, 336) read-only view over several shards' memory-mapped states.

    Supports ``x[rows]`` and ``x[rows, frame]`` for an integer array (or list) of rows,
    returning an ordinary float32 array in the order asked for.
    """

    def __init__(self, parts: list[np.ndarray]):
        if not parts:
            raise MotionFormatError("no shards")
        frames = {p.shape[1] for p in parts}
        if len(frames) != 1 or parts[0].shape[2] != STATE_SIZE:
            raise MotionFormatError(f"shards disagree on the motion shape: {sorted(frames)} frames")
        self.parts = parts
        self.starts = np.cumsum([0] + [p.shape[0] for p in parts])
        self.shape = (int(self.starts[-1]), parts[0].shape[1], STATE_SIZE)
        self.ndim = 3
        self.dtype = np.dtype(np.float32)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key) -> np.ndarray:
        frame = slice(None)
        if isinstance(key, tuple):
            key, frame = key
        rows = np.asarray(key, dtype=np.int64)
        scalar = rows.ndim == 0
        rows = np.atleast_1d(rows)
        if rows.size and (rows.min() < 0 or rows.max() >= self.shape[0]):
            raise IndexError(f"rows outside 0..{self.shape[0] - 1}")
        shard = np.searchsorted(self.starts, rows, side="right") - 1
        sample = self.parts[0][0][frame]
        out = np.empty((len(rows),) + sample.shape, dtype=np.float32)
        for s in np.unique(shard):
            pick = np.nonzero(shard == s)[0]
            local = rows[pick] - self.starts[s]
            out[pick] = self.parts[s][local, frame]
        return out[0] if scalar else out


@dataclass(frozen=True)
class MappedDataset:
    """A dataset folder with memory-mapped states; small arrays in memory."""

    states: ShardedStates
    offsets: np.ndarray
    object_index: np.ndarray
    object_pose: np.ndarray
    anchor_id: np.ndarray
    object_points: np.ndarray
    object_kind: np.ndarray
    action: str
    fps: float
    files: tuple[str, ...]

    def __len__(self) -> int:
        return self.states.shape[0]

    @property
    def bone_lengths(self) -> np.ndarray:
        return np.linalg.norm(self.offsets[:, 1:], axis=-1)

    def materialize(self, rows=None) -> InteractionShard:
        """The rows (default all) as an in-memory ``InteractionShard``."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows, dtype=np.int64)
        used, index = np.unique(self.object_index[rows], return_inverse=True)
        return InteractionShard(
            self.states[rows], self.offsets[rows], index.astype(np.int64), self.object_pose[rows],
            self.anchor_id[rows], self.object_points[used], self.object_kind[used], self.action, self.fps,
        )


def open_dataset_dir(directory: str | os.PathLike, max_points: int | None = None) -> MappedDataset:
    """Every ``shard-*.npz`` of a folder, in name order, states memory-mapped.

    max_points keeps only the first points of each object (the shards' points are
    independent uniform surface samples, so the first ones are a uniform sample too).
    """
    files = dataset_files(directory)
    parts, small, shift = [], [], 0
    for f in files:
        parts.append(map_npz_member(f, "states"))
        try:
            with np.load(f, allow_pickle=False) as d:
                small.append({k: d[k] for k in ("offsets", "object_index", "object_pose", "anchor_id",
                                                "object_points", "object_kind", "action", "fps")})
        except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise MotionFormatError(f"cannot read dataset shard {os.fspath(f)!r}: {exc}") from exc
        if parts[-1].shape[0] != small[-1]["offsets"].shape[0]:
            raise MotionFormatError(f"{f}: states and offsets disagree on the number of motions")
        small[-1]["object_index"] = small[-1]["object_index"] + shift
        if max_points is not None:
            small[-1]["object_points"] = np.ascontiguousarray(small[-1]["object_points"][:, :max_points])
        shift += small[-1]["object_points"].shape[0]
    actions = {str(s["action"]) for s in small}
    if len(actions) != 1:
        raise MotionFormatError(f"cannot join shards of different actions: {sorted(actions)}")
    points = {s["object_points"].shape[1] for s in small}
    if len(points) != 1:
        raise MotionFormatError(f"shards disagree on the number of object points: {sorted(points)}")
    join = lambda k: np.concatenate([s[k] for s in small])  # noqa: E731
    return MappedDataset(
        ShardedStates(parts), join("offsets"), join("object_index"), join("object_pose"), join("anchor_id"),
        join("object_points"), join("object_kind"), actions.pop(), float(small[0]["fps"]),
        tuple(os.fspath(f) for f in files),
    )

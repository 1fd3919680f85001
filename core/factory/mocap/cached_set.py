"""The whole CMU set, converted once and cached; rebuilt when the sources change.

The cache is one .npz per source state, named after a hash of the loader version and
of every source file's bytes (so an edited, added or removed clip rebuilds it). It holds
all clips' rotations and root paths concatenated, their skeletons, and the per-clip
metadata and rejections as JSON.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from core.errors import MocapError
from core.factory.mocap.cmu import ClipInfo, MocapClip, RejectedClip, read_manifest, try_load_cmu_clip
from core.motion.motion import Motion
from core.skeleton import Skeleton

# Bump when the conversion changes, so old caches are not reused.
LOADER_VERSION = 2


@dataclass(frozen=True)
class MocapDataset:
    clips: tuple[MocapClip, ...]
    rejected: tuple[RejectedClip, ...]

    def by_category(self, *categories: str) -> list[MocapClip]:
        return [c for c in self.clips if c.info.category in categories]

    def minutes_per_category(self) -> dict[str, float]:
        minutes: dict[str, float] = {}
        for c in self.clips:
            minutes[c.info.category] = minutes.get(c.info.category, 0.0) + c.motion.num_frames / c.motion.fps / 60
        return dict(sorted(minutes.items()))

    def clips_per_category(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for c in self.clips:
            counts[c.info.category] = counts.get(c.info.category, 0) + 1
        return dict(sorted(counts.items()))

    @property
    def total_minutes(self) -> float:
        return sum(self.minutes_per_category().values())


def default_mocap_dir() -> Path | None:
    """$NIFTY_MOCAP_DIR, else ``../shared/mocap/cmu`` beside the repository if present."""
    env = os.environ.get("NIFTY_MOCAP_DIR")
    if env:
        return Path(env)
    candidate = Path(__file__).resolve().parents[3].parent / "shared" / "mocap" / "cmu"  # <repo>/../shared
    return candidate if candidate.is_dir() else None


def default_cache_dir() -> Path:
    """$NIFTY_CACHE_DIR, else ~/.cache/nifty."""
    env = os.environ.get("NIFTY_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "nifty"


def sources_hash(mocap_dir: str | os.PathLike, infos: list[ClipInfo]) -> str:
    digest = hashlib.sha256(f"cmu-loader-{LOADER_VERSION}".encode())
    root = Path(mocap_dir)
    for info in infos:
        digest.update(info.path.encode() + b"\0" + info.category.encode() + b"\0")
        try:
            digest.update(hashlib.sha256((root / info.path).read_bytes()).digest())
        except OSError:
            digest.update(b"<missing>")
    return digest.hexdigest()[:20]


def _save_cache(path: Path, dataset: MocapDataset) -> None:
    clips = dataset.clips
    lengths = np.array([c.motion.num_frames for c in clips], dtype=np.int64)
    meta = {
        "clips": [
            {"info": asdict(c.info), "floor_height_m": c.floor_height_m,
             "kept_source_frames": list(c.kept_source_frames), "source_frames": c.source_frames}
            for c in clips
        ],
        "rejected": [{"info": asdict(r.info), "reason": r.reason} for r in dataset.rejected],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        rotations=np.concatenate([c.motion.rotations for c in clips]).astype(np.float32) if clips else np.zeros((0, 22, 4), np.float32),
        root_translation=np.concatenate([c.motion.root_translation for c in clips]).astype(np.float32) if clips else np.zeros((0, 3), np.float32),
        offsets=np.stack([c.motion.skeleton.offsets for c in clips]) if clips else np.zeros((0, 22, 3)),
        lengths=lengths,
        meta=np.array(json.dumps(meta)),
    )
    os.replace(tmp, path)


def _load_cache(path: Path) -> MocapDataset:
    with np.load(path, allow_pickle=False) as data:
        rotations, translation = data["rotations"], data["root_translation"]
        offsets, lengths = data["offsets"], data["lengths"]
        meta = json.loads(str(data["meta"]))
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    clips = tuple(
        MocapClip(
            ClipInfo(**m["info"]),
            Motion(rotations[bounds[i]:bounds[i + 1]], translation[bounds[i]:bounds[i + 1]], Skeleton(offsets[i]), 30.0),
            m["floor_height_m"], tuple(m["kept_source_frames"]), m["source_frames"],
        )
        for i, m in enumerate(meta["clips"])
    )
    rejected = tuple(RejectedClip(ClipInfo(**r["info"]), r["reason"]) for r in meta["rejected"])
    return MocapDataset(clips, rejected)


def load_mocap_dataset(
    mocap_dir: str | os.PathLike | None = None,
    cache_dir: str | os.PathLike | None = None,
    *,
    progress: Callable[[int, int, str], None] | None = None,
) -> MocapDataset:
    """Load every clip of the manifest, from the cache when the sources are unchanged.

    progress(done, total, clip) is called while converting (not when cached).
    """
    if mocap_dir is None:
        mocap_dir = default_mocap_dir()
        if mocap_dir is None:
            raise MocapError(
                "no mocap folder given and ../shared/mocap/cmu not found: pass the folder of "
                "CMU BVH files (see README, 'Motion capture data')"
            )
    infos = read_manifest(mocap_dir)
    if not infos:
        raise MocapError(f"no BVH clips found in {os.fspath(mocap_dir)!r}")
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache_file = cache / f"cmu-{sources_hash(mocap_dir, infos)}.npz"
    if cache_file.exists():
        try:
            return _load_cache(cache_file)
        except Exception:  # a damaged cache is rebuilt, never trusted
            cache_file.unlink(missing_ok=True)
    loaded, rejected = [], []
    for k, info in enumerate(infos):
        result = try_load_cmu_clip(mocap_dir, info)
        (loaded if isinstance(result, MocapClip) else rejected).append(result)
        if progress is not None:
            progress(k + 1, len(infos), info.clip)
    # Stored as float32: round now, so a fresh load and a cached load are identical.
    loaded = [
        MocapClip(
            c.info,
            Motion(c.motion.rotations.astype(np.float32), c.motion.root_translation.astype(np.float32), c.motion.skeleton, c.motion.fps),
            c.floor_height_m, c.kept_source_frames, c.source_frames,
        )
        for c in loaded
    ]
    dataset = MocapDataset(tuple(loaded), tuple(rejected))
    try:
        _save_cache(cache_file, dataset)
    except OSError:
        pass  # a read-only cache folder only costs speed
    return dataset

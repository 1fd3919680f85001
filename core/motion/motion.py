"""The motion container every stage passes around, and the .npz format every command
shares (``mocap --convert``, ``sample``, ``metrics``).

File format (``save_motion_npz``):
    joints            (F, 22, 3) float32, world positions in metres, Z up, floor at z=0
    joint_names       (22,) str
    parents           (22,) int64, -1 for the root
    fps               () float64 (30 inside core)
    rotations         (F, 22, 4) float32, local joint rotations as quaternions (w, x, y, z)
    root_translation  (F, 3) float32, world pelvis position
    offsets           (22, 3) float64, the skeleton's rest offsets (so FK is reproducible)
plus any extra arrays a command adds (candidate scores, ...).
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass

import numpy as np
import torch

from core.errors import MotionFormatError
from core.rotations import matrix_from_quat, quat_from_matrix
from core.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton, forward_kinematics


@dataclass(frozen=True)
class Motion:
    """A motion on the 22-joint skeleton.

    rotations: (F, 22, 4) float64 local quaternions (w, x, y, z).
    root_translation: (F, 3) float64 world pelvis positions, metres.
    skeleton: the rest offsets.
    fps: frames per second.
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    skeleton: Skeleton
    fps: float = 30.0

    def __post_init__(self):
        rot = np.asarray(self.rotations, dtype=np.float64)
        trans = np.asarray(self.root_translation, dtype=np.float64)
        if rot.ndim != 3 or rot.shape[1:] != (NUM_JOINTS, 4):
            raise MotionFormatError(f"rotations must be (frames, {NUM_JOINTS}, 4), got {rot.shape}")
        if trans.shape != (rot.shape[0], 3):
            raise MotionFormatError(
                f"root_translation must be ({rot.shape[0]}, 3) to match rotations, got {trans.shape}"
            )
        if not (np.isfinite(rot).all() and np.isfinite(trans).all()):
            raise MotionFormatError("motion contains NaN or inf values")
        if not self.fps > 0:
            raise MotionFormatError(f"fps must be positive, got {self.fps}")
        # the motion's own copies: what it computes from them is kept (below), so an array
        # the caller goes on changing must not be its (nothing changes a motion's own)
        rot, trans = rot.copy(), trans.copy()
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "root_translation", trans)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "_kept", {})

    @classmethod
    def from_matrices(cls, local_rotations, root_translation, skeleton: Skeleton, fps: float = 30.0) -> "Motion":
        """Build from (F, 22, 3, 3) local rotation matrices."""
        return cls(quat_from_matrix(np.asarray(local_rotations, dtype=np.float64)), root_translation, skeleton, fps)

    @property
    def num_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        """Seconds covered by the frames (last instant minus first)."""
        return (self.num_frames - 1) / self.fps

    def _kept_value(self, name: str, compute):
        # computed once per motion (the generation path asks for the same matrices and
        # joints of a candidate several times: ranking, finishing, keying)
        if name not in self._kept:
            self._kept[name] = compute()
        return self._kept[name]

    def _matrices(self) -> np.ndarray:
        return self._kept_value("matrices", lambda: matrix_from_quat(self.rotations))

    def rotation_matrices(self) -> np.ndarray:
        """(F, 22, 3, 3) float64 local rotation matrices (a fresh copy: the caller's)."""
        return self._matrices().copy()

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (F, 22, 3) and world rotations (F, 22, 3, 3), float64
        (fresh copies)."""
        def compute():
            pos, rot = forward_kinematics(torch.from_numpy(self._matrices()), torch.from_numpy(self.root_translation),
                                          self.skeleton.offsets)
            return pos.numpy(), rot.numpy()

        pos, rot = self._kept_value("kinematics", compute)
        return pos.copy(), rot.copy()

    def joints(self) -> np.ndarray:
        """(F, 22, 3) float64 world joint positions."""
        return self.forward_kinematics()[0]

    def _keep_kinematics(self, matrices: np.ndarray, positions: np.ndarray, world_rotations: np.ndarray) -> None:
        # what ``_matrices`` and ``forward_kinematics`` would compute (``kinematics_together``)
        self._kept.setdefault("matrices", matrices)
        self._kept.setdefault("kinematics", (positions, world_rotations))

    def slice(self, start: int, stop: int) -> "Motion":
        return Motion(self.rotations[start:stop], self.root_translation[start:stop], self.skeleton, self.fps)


def kinematics_together(motions) -> None:
    """Each motion's rotation matrices and forward kinematics, computed in one batch per
    skeleton and kept by the motion: what its ``rotation_matrices`` and
    ``forward_kinematics`` give (every frame is computed alone either way). The
    generation path's candidates are read by the ranking's parts and the finishing; one
    batch instead of one pass per candidate and part."""
    groups: dict[bytes, list[Motion]] = {}
    for m in motions:
        if "kinematics" not in m._kept:
            groups.setdefault(np.asarray(m.skeleton.offsets).tobytes(), []).append(m)
    for members in groups.values():
        matrices = matrix_from_quat(np.concatenate([m.rotations for m in members]))
        root = np.concatenate([m.root_translation for m in members])
        pos, rot = forward_kinematics(torch.from_numpy(matrices), torch.from_numpy(root), members[0].skeleton.offsets)
        pos, rot = pos.numpy(), rot.numpy()
        ends = np.cumsum([m.num_frames for m in members])
        for m, b in zip(members, ends):
            a = b - m.num_frames
            m._keep_kinematics(matrices[a:b], pos[a:b], rot[a:b])


def save_motion_npz(path: str | os.PathLike, motion: Motion, **extra: np.ndarray) -> None:
    """Write ``motion`` (and extra arrays) in the shared format; atomic (temp + rename)."""
    path = os.fspath(path)
    arrays = {
        "joints": motion.joints().astype(np.float32),
        "joint_names": np.array(JOINT_NAMES),
        "parents": np.array(PARENTS, dtype=np.int64),
        "fps": np.float64(motion.fps),
        "rotations": motion.rotations.astype(np.float32),
        "root_translation": motion.root_translation.astype(np.float32),
        "offsets": motion.skeleton.offsets,
    }
    clash = set(extra) & set(arrays)
    if clash:
        raise ValueError(f"extra arrays may not replace the motion's own: {sorted(clash)}")
    arrays.update({k: np.asarray(v) for k, v in extra.items()})
    tmp = path + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


MAX_FILE_FRAMES = 1_000_000  # a motion file longer than this is no animation (9 hours at 30 fps)
# No array of a motion file is larger (a million frames of joints are 264 MB as float32).
MAX_ARRAY_BYTES = 4 << 30


def _check_array_sizes(path, where: str) -> None:
    """Before numpy allocates anything: every array's header (shape x dtype) must fit in
    the bytes its member holds and under MAX_ARRAY_BYTES (a corrupt header asked numpy for
    112 GiB: tools/fuzz_inputs.py). Files that are no zip are left to np.load's message."""
    from numpy.lib import format as npy

    if not zipfile.is_zipfile(path):
        return
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with z.open(info) as f:
                version = npy.read_magic(f)
                shape, _, dtype = (npy.read_array_header_1_0(f) if version == (1, 0) else
                                   npy.read_array_header_2_0(f) if version == (2, 0) else
                                   npy._read_array_header(f, version))
            count = 1
            for n in shape:
                count *= int(n)
            nbytes = count * dtype.itemsize
            if nbytes < 0 or count < 0 or dtype.itemsize < 0:
                raise MotionFormatError(f"cannot read {where}: its array {info.filename[:-4]!r} has a damaged header "
                                        f"({shape} {dtype})")
            if nbytes > min(info.file_size, MAX_ARRAY_BYTES):
                raise MotionFormatError(
                    f"cannot read {where}: its array {info.filename[:-4]!r} claims {shape} {dtype} "
                    f"({nbytes / 2**20:,.0f} MiB) but the file holds {info.file_size / 2**20:,.1f} MiB of it: "
                    "the file is damaged")


def load_motion_npz(path: str | os.PathLike) -> tuple[Motion, dict[str, np.ndarray]]:
    """Read a motion file. Returns the motion and a dict of the file's other arrays.

    Files without ``offsets`` (written by other tools) get a skeleton whose offsets are
    measured from the first frame's joints; then ``joints`` must be present.
    """
    where = f"motion file {os.fspath(path)!r}"
    try:
        _check_array_sizes(path, where)
        with np.load(os.fspath(path), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except MotionFormatError:
        raise
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - a corrupt archive or .npy header raises many kinds (zip, tokenize, ...)
        raise MotionFormatError(f"cannot read {where}: {str(exc)[:300] or type(exc).__name__}") from exc
    for key in ("rotations", "root_translation"):
        if key not in arrays:
            raise MotionFormatError(f"{where} has no {key!r} array")
    names = arrays.get("joint_names")
    if names is not None and (np.ndim(names) != 1 or tuple(str(n) for n in names) != JOINT_NAMES):
        raise MotionFormatError(f"{where} is not on the 22-joint skeleton")
    rotations = _numbers(arrays, "rotations", where)
    if rotations.ndim != 3 or rotations.shape[1:] != (NUM_JOINTS, 4) or rotations.shape[0] < 1:
        raise MotionFormatError(f"{where}: rotations must be (frames >= 1, {NUM_JOINTS}, 4), got {rotations.shape}")
    if len(rotations) > MAX_FILE_FRAMES:
        raise MotionFormatError(f"{where} has {len(rotations):,} frames; at most {MAX_FILE_FRAMES:,} are read")
    norms = np.linalg.norm(rotations, axis=-1)
    if not np.isfinite(norms).all() or (norms < 1e-6).any():
        raise MotionFormatError(f"{where}: its rotations hold NaN, inf or all-zero quaternions (w, x, y, z)")
    root_translation = _numbers(arrays, "root_translation", where)
    if root_translation.shape != (len(rotations), 3) or not np.isfinite(root_translation).all():
        raise MotionFormatError(f"{where}: root_translation must be ({len(rotations)}, 3) finite metres to match the "
                                f"rotations, got shape {root_translation.shape}")
    if "offsets" in arrays:
        offsets = _numbers(arrays, "offsets", where)
        if offsets.shape != (NUM_JOINTS, 3) or not np.isfinite(offsets).all():
            raise MotionFormatError(f"{where}: offsets must be ({NUM_JOINTS}, 3) finite metres, got shape {offsets.shape}")
        skeleton = Skeleton(offsets)
    elif "joints" in arrays:
        from core.motion.offsets import skeleton_from_posed_joints

        joints = _numbers(arrays, "joints", where)
        if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3) or len(joints) < 1 or not np.isfinite(joints[0]).all():
            raise MotionFormatError(f"{where}: joints must be (frames, {NUM_JOINTS}, 3) finite metres, got {joints.shape}")
        skeleton = skeleton_from_posed_joints(joints[0], rotations[0])
    else:
        raise MotionFormatError(f"{where} has neither 'offsets' nor 'joints'")
    try:
        fps = float(arrays.get("fps", 30.0))
    except (TypeError, ValueError) as exc:
        raise MotionFormatError(f"{where}: fps is not a number") from exc
    if not (np.isfinite(fps) and 0 < fps <= 1000):
        raise MotionFormatError(f"{where}: fps must be in (0, 1000], got {fps}")
    skeleton, root_translation = _in_metres(skeleton, root_translation, where)
    motion = Motion(rotations, root_translation, skeleton, fps)
    own = {"joints", "joint_names", "parents", "fps", "rotations", "root_translation", "offsets"}
    return motion, {k: v for k, v in arrays.items() if k not in own}


def _in_metres(skeleton: Skeleton, root_translation: np.ndarray, where: str) -> tuple[Skeleton, np.ndarray]:
    """The file's skeleton and root in metres: a file whose skeleton is a person in
    centimetres or millimetres (``core.motion.units``, from its largest rest span) is
    scaled to metres, with a UnitsWarning that says so; one that is no person in any
    unit is refused."""
    import warnings

    from core.motion.units import UnitsWarning, guess_metres_per_unit

    span = float(np.ptp(skeleton.rest_positions(), axis=0).max())
    factor, name = guess_metres_per_unit(span, where)
    if factor == 1.0:
        return skeleton, root_translation
    warnings.warn(UnitsWarning(
        f"{where}: its skeleton is {span:.4g} units tall, a person in {name}: read as {name} and scaled to metres "
        f"(the format is metres; write it in metres to silence this)"), stacklevel=3)
    return Skeleton(np.asarray(skeleton.offsets, dtype=np.float64) * factor), \
        np.asarray(root_translation, dtype=np.float64) * factor


def _numbers(arrays: dict, key: str, where: str) -> np.ndarray:
    """``arrays[key]`` as float64, or MotionFormatError (text, complex numbers, ...)."""
    a = np.asarray(arrays[key])  # a member that is no .npy is read as bytes
    if a.dtype.kind not in "biuf":
        raise MotionFormatError(f"{where}: {key} must hold numbers, got {a.dtype} values")
    return np.asarray(a, dtype=np.float64)

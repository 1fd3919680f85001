"""The 22-joint SMPL-compatible skeleton every stage shares, and forward kinematics.

Rest pose: a T-pose standing on the floor, facing +Y, Z up, so the person's left is -X
(right-handed world, Blender's axes). A skeleton is fully described by its rest
``offsets``: offsets[j] is joint j's rest position minus its parent's, in metres;
offsets[0] (the pelvis) is zero because the root translation places the pelvis.

Local rotations rotate a joint's children about the joint, relative to the rest pose:
world_rotation[j] = world_rotation[parent[j]] @ local_rotation[j], and
position[j] = position[parent[j]] + world_rotation[parent[j]] @ offsets[j].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
NUM_JOINTS = len(JOINT_NAMES)
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

# Joint j's mirror image under a left-right reflection.
MIRROR_INDEX: tuple[int, ...] = tuple(
    JOINT_INDEX[
        name.replace("left_", "\0").replace("right_", "left_").replace("\0", "right_")
    ]
    for name in JOINT_NAMES
)

FOOT_JOINTS = (JOINT_INDEX["left_ankle"], JOINT_INDEX["right_ankle"],
               JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"])

# Unit directions of each bone in the rest T-pose (child minus parent), the mean over
# the CMU subjects after conversion to our axes, made left-right symmetric
# (tools/compute_template_skeleton.py prints these). Used to build a skeleton from bone
# lengths alone (a user's character, a body-shape condition).
_TEMPLATE_OFFSETS_M = np.array(
    [
        [0.0000, 0.0000, 0.0000],  # pelvis
        [-0.0878, -0.0098, 0.0264],  # left_hip
        [0.0878, -0.0098, 0.0264],  # right_hip
        [0.0000, -0.0073, 0.2069],  # spine1
        [0.0030, 0.0329, -0.3664],  # left_knee
        [-0.0030, 0.0329, -0.3664],  # right_knee
        [0.0000, -0.0049, 0.1170],  # spine2
        [0.0112, -0.0328, -0.4524],  # left_ankle
        [-0.0112, -0.0328, -0.4524],  # right_ankle
        [0.0000, -0.0110, 0.1109],  # spine3
        [-0.0112, 0.1210, -0.0370],  # left_foot
        [0.0112, 0.1210, -0.0370],  # right_foot
        [0.0000, -0.0110, 0.1109],  # neck
        [-0.0268, -0.0378, 0.0816],  # left_collar
        [0.0268, -0.0378, 0.0816],  # right_collar
        [0.0000, 0.0122, 0.0707],  # head
        [-0.0877, 0.0146, -0.0195],  # left_shoulder
        [0.0877, 0.0146, -0.0195],  # right_shoulder
        [-0.2816, 0.0049, -0.0171],  # left_elbow
        [0.2816, 0.0049, -0.0171],  # right_elbow
        [-0.2257, 0.0707, 0.0077],  # left_wrist
        [0.2257, 0.0707, 0.0077],  # right_wrist
    ]
)


@dataclass(frozen=True)
class Skeleton:
    """A 22-joint skeleton: ``offsets`` (22, 3) float64 rest offsets in metres."""

    offsets: np.ndarray

    def __post_init__(self):
        offsets = np.asarray(self.offsets, dtype=np.float64)
        if offsets.shape != (NUM_JOINTS, 3):
            raise ValueError(f"offsets must be ({NUM_JOINTS}, 3), got {offsets.shape}")
        offsets = offsets.copy()
        offsets.setflags(write=False)
        object.__setattr__(self, "offsets", offsets)

    @property
    def bone_lengths(self) -> np.ndarray:
        """(21,) lengths of the bones to joints 1..21, metres."""
        return np.linalg.norm(self.offsets[1:], axis=-1)

    @classmethod
    def from_bone_lengths(cls, lengths) -> "Skeleton":
        """A skeleton with the template's bone directions and the given (21,) lengths."""
        lengths = np.asarray(lengths, dtype=np.float64)
        if lengths.shape != (NUM_JOINTS - 1,):
            raise ValueError(f"bone lengths must be ({NUM_JOINTS - 1},), got {lengths.shape}")
        directions = _TEMPLATE_OFFSETS_M[1:] / np.linalg.norm(_TEMPLATE_OFFSETS_M[1:], axis=-1, keepdims=True)
        return cls(np.concatenate([np.zeros((1, 3)), directions * lengths[:, None]], axis=0))

    @classmethod
    def template(cls) -> "Skeleton":
        """The mean CMU subject (about 1.75 m tall)."""
        return cls(_TEMPLATE_OFFSETS_M)

    def rest_positions(self) -> np.ndarray:
        """(22, 3) joint positions of the rest pose with the pelvis at the origin."""
        positions = np.zeros((NUM_JOINTS, 3))
        for j in range(1, NUM_JOINTS):
            positions[j] = positions[PARENTS[j]] + self.offsets[j]
        return positions

    def pelvis_height(self) -> float:
        """Height of the pelvis above the lowest foot joint in the rest pose, metres."""
        rest = self.rest_positions()
        return float(-rest[list(FOOT_JOINTS), 2].min())

    def mirrored(self) -> "Skeleton":
        """The skeleton reflected left-right (x -> -x, left and right joints swapped)."""
        return Skeleton(self.offsets[list(MIRROR_INDEX)] * np.array([-1.0, 1.0, 1.0]))


def forward_kinematics(
    local_rotations: torch.Tensor, root_translation: torch.Tensor, offsets
) -> tuple[torch.Tensor, torch.Tensor]:
    """Batched forward kinematics.

    Args:
        local_rotations: (..., 22, 3, 3) local joint rotation matrices.
        root_translation: (..., 3) world position of the pelvis.
        offsets: (22, 3) or (..., 22, 3) rest offsets (a Skeleton's ``offsets``).

    Returns:
        positions (..., 22, 3) and world rotations (..., 22, 3, 3), same dtype as
        ``local_rotations``.
    """
    dtype = local_rotations.dtype
    if not torch.is_tensor(offsets):
        offsets = torch.from_numpy(np.array(offsets, dtype=np.float64))
    offsets = offsets.to(dtype)
    # the world rotations one level of the tree at a time (its joints are contiguous,
    # their parents all on the level above): 7 batched steps instead of 21 per-joint ones
    world_rot = [local_rotations[..., :1, :, :]]
    for (a, b), parents in _LEVELS:
        world_rot.append(_take(world_rot[-1], parents, -3) @ local_rotations[..., a:b, :, :])
    world = torch.cat(world_rot, dim=-3)
    # then every bone's step at once, its parent's world rotation times its offset, and
    # each joint the root plus the steps down to it (one product with the 0/1 matrix of
    # each joint's bones): the sums of level by level, to rounding, in fewer operations
    # (measured 25-30% faster for the guidance's single poses, forward and backward)
    steps = (world.index_select(-3, _PARENT_INDEX) @ offsets[..., 1:, :, None])[..., 0]   # (..., 21, 3)
    batch = steps.shape[:-2]
    down = (steps.transpose(-1, -2).reshape(-1, NUM_JOINTS - 1) @ _BONES_TO.to(dtype).T).reshape(batch + (3, NUM_JOINTS))
    positions = root_translation.to(dtype)[..., None, :] + down.transpose(-1, -2)
    return positions, world


def _take(x: torch.Tensor, where, dim: int) -> torch.Tensor:
    """x's entries ``where`` (a slice, one index to repeat, or an index tensor) along ``dim``: a
    view where it can be one (fancy indexing's backward is a scatter: slower)."""
    if isinstance(where, slice):
        return x.narrow(dim, where.start, where.stop - where.start)
    if isinstance(where, tuple):
        index, count = where
        shape = list(x.shape)
        shape[dim] = count
        return x.narrow(dim, index, 1).expand(shape)
    return x.index_select(dim, where.to(x.device))


def _places(indices: list[int]):
    """A list of places as a slice where they run on, (index, count) where they repeat one,
    else an index tensor (made once here, not in every forward kinematics)."""
    if len(set(indices)) == 1:
        return indices[0], len(indices)
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return torch.tensor(indices)


def _tree_levels() -> tuple:
    """((first, stop) joints of each level below the root, their parents' places on the
    level above: ``_places``); the joints are numbered level by level."""
    depth = [0] * NUM_JOINTS
    for j in range(1, NUM_JOINTS):
        depth[j] = depth[PARENTS[j]] + 1
    assert depth == sorted(depth), "joints are numbered level by level"
    levels, start = [], 1
    for d in range(1, max(depth) + 1):
        stop = depth.index(d + 1) if d + 1 in depth else NUM_JOINTS
        above = [j for j in range(NUM_JOINTS) if depth[j] == d - 1]
        levels.append(((start, stop), _places([above.index(PARENTS[j]) for j in range(start, stop)])))
        start = stop
    return tuple(levels)


_LEVELS = _tree_levels()
_PARENT_INDEX = torch.tensor(PARENTS[1:])


def _bones_to() -> torch.Tensor:
    """(22, 21): row j is 1 at the bones (joints 1..21, by their child) from the root down to j."""
    bones = torch.zeros(NUM_JOINTS, NUM_JOINTS - 1, dtype=torch.float64)
    for j in range(1, NUM_JOINTS):
        k = j
        while k != 0:
            bones[j, k - 1] = 1.0
            k = PARENTS[k]
    return bones


_BONES_TO = _bones_to()


_REFLECT_X = np.diag([-1.0, 1.0, 1.0])


def mirror_motion(local_rotations, root_translation, skeleton: Skeleton):
    """Reflect a motion left-right across the YZ plane (x -> -x).

    Args:
        local_rotations: (..., 22, 3, 3) numpy or torch.
        root_translation: (..., 3).
        skeleton: the motion's skeleton.

    Returns:
        (local_rotations, root_translation, skeleton) of the mirrored motion; FK of the
        result equals FK of the input with x negated and left/right joints swapped.
        Mirroring twice gives the input back exactly.
    """
    is_torch = torch.is_tensor(local_rotations)
    rot = local_rotations.numpy() if is_torch else np.asarray(local_rotations)
    trans = root_translation.numpy() if torch.is_tensor(root_translation) else np.asarray(root_translation)
    m = _REFLECT_X.astype(rot.dtype)
    # A reflected rotation is M R M; the joints trade places with their mirror images.
    mirrored_rot = m @ rot[..., list(MIRROR_INDEX), :, :] @ m
    mirrored_trans = trans * np.array([-1.0, 1.0, 1.0], dtype=trans.dtype)
    if is_torch:
        return torch.from_numpy(mirrored_rot), torch.from_numpy(mirrored_trans), skeleton.mirrored()
    return mirrored_rot, mirrored_trans, skeleton.mirrored()

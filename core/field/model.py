"""The object interaction field F_phi and the paper's two ablations.

Every field maps a simplified pose in the object's canonical frame, (B, 23, 3) (see
``core.field.pose``), and the object's surface points (B, P, 3) to an *energy* (B,)
that is zero for a valid interaction pose; guidance descends its gradient.

* ``InteractionField`` (the method): predicts the offset dX (B, 23, 3) such that X + dX
  is a valid interaction pose; energy = ||dX||^2 (sum over the 69 numbers). A small
  transformer: one token per pose point (its position plus a learned point embedding)
  and one object token (a PointNet over the points), so one field serves many objects.
  With ``local=True`` (our addition, an experiment; the shipped fields are without it)
  each pose point's token also gets the vector to its nearest object point: on held-out
  seats the object token alone leaves the field's zero a few cm off the seat.
  With ``frames`` > 1 (the paper's ablation of the field's input frames) the field reads
  the last ``frames`` poses (B, frames, 23, 3), oldest first: each pose point's token
  gets its last position and its earlier positions relative to the last (its recent
  motion); the offset is still the last pose's.
  With ``frame="person"`` (the paper's ablation of the field's frame) the pose and the
  object's points are first moved into the person's own frame (origin on the floor
  under the root, +y the way the hips face, z up) and the predicted offsets turned back:
  the field then sees the object relative to the body instead of the body in the
  object's canonical frame. The object token is then computed per pose.
* ``DistanceField`` (ablation): the same network predicting one number, the distance
  ||Y - X|| to a valid pose; energy = distance^2.
* ``NearestAnchorField`` (ablation, non-parametric): the offset to the nearest training
  anchor pose (last frames of the training motions, in their objects' frames);
  energy = ||anchor - X||^2.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import torch
from torch import nn

from core.diffusion.denoiser import PointNet
from core.field.pose import POSE_POINTS, ROOT_POINT, last_pose

FIELD_KINDS = ("offset", "distance", "nearest_anchor")
FIELD_FRAMES = ("object", "person")


@dataclass(frozen=True)
class FieldConfig:
    """Hyper-parameters of a learned field; saved as JSON next to the weights."""

    kind: str = "offset"          # "offset" (the method) or "distance" (ablation)
    d_model: int = 128
    layers: int = 3
    heads: int = 4
    ff_mult: int = 2
    dropout: float = 0.0
    points: int = 256             # object points the PointNet sees (the first ones: a uniform subset)
    local: bool = False           # also give each pose point the vector to its nearest object point
    local_points: int = 1024      # object points that nearest vector is found among
    markers: int = 0              # body-surface markers after the 23 pose points (core.field.markers)
    frames: int = 1               # input frames: the last pose (the paper's field) or a window ending in it
    frame: str = "object"         # "object": the object's canonical frame (the paper's); "person": the person's

    def __post_init__(self):
        if self.kind not in ("offset", "distance"):
            raise ValueError(f"a learned field's kind is 'offset' or 'distance', got {self.kind!r}")
        if self.frames < 1:
            raise ValueError(f"a field reads at least 1 input frame, got {self.frames}")
        if self.frame not in FIELD_FRAMES:
            raise ValueError(f"a field's frame is one of {FIELD_FRAMES}, got {self.frame!r}")

    def save(self, path: str | os.PathLike) -> None:
        with open(path, "w") as f:
            f.write(json.dumps(asdict(self), indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "FieldConfig":
        with open(path) as f:
            return cls(**json.loads(f.read()))


class InteractionField(nn.Module):
    """A learned field (offset or, for the ablation, single distance)."""

    def __init__(self, config: FieldConfig = FieldConfig()):
        super().__init__()
        self.config = config
        d = config.d_model
        self.points = PointNet(d)
        self.pose_in = nn.Linear(3 * config.frames + (3 if config.local else 0), d)
        self.embedding = nn.Parameter(torch.randn(POSE_POINTS + config.markers + 1, d) * 0.02)
        layer = nn.TransformerEncoderLayer(
            d, config.heads, config.ff_mult * d, config.dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, 3 if config.kind == "offset" else 1)

    def encode_object(self, object_points: torch.Tensor) -> torch.Tensor:
        """(B, P, 3) -> (B, d); reusable across sampler steps."""
        return self.points(object_points[:, : self.config.points])

    def predict(self, pose: torch.Tensor, object_points: torch.Tensor | None = None,
                object_token: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 23 + markers, 3), or with ``frames`` > 1 the window (B, frames, 23 + markers, 3)
        -> offsets of the last pose (B, 23 + markers, 3) or distances (B,)."""
        turn = None
        if self.config.frame == "person":
            origin, turn = person_frame(last_pose(pose))
            pose = ((pose.reshape(pose.shape[0], -1, 3) - origin[:, None]) @ turn).reshape(pose.shape)
            object_points = (object_points.to(pose.dtype) - origin[:, None]) @ turn
            object_token = None                        # the object as this pose sees it
        if object_token is None:
            object_token = self.encode_object(object_points)
        features = self.pose_features(pose)
        last = last_pose(pose)
        if self.config.local:
            features = torch.cat([features, nearest_surface_vector(last, object_points[:, : self.config.local_points])],
                                 dim=-1)
        tokens = torch.cat([object_token[:, None], self.pose_in(features)], dim=1) + self.embedding
        h = self.norm(self.encoder(tokens))
        if self.config.kind == "offset":
            offsets = self.out(h[:, 1:])
            return offsets if turn is None else offsets @ turn.transpose(1, 2)   # back to the object's frame
        return self.out(h[:, 0])[:, 0]

    def pose_features(self, pose: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) or (B, T, N, 3) -> (B, N, 3 T): each point's last position, then its
        earlier positions relative to it (oldest first)."""
        frames = self.config.frames
        if pose.ndim == 3:
            pose = pose[:, None]
        if pose.shape[1] != frames:
            raise ValueError(f"this field reads {frames} input frame(s), got a pose of {pose.shape[1]}")
        last = pose[:, -1]
        if frames == 1:
            return last
        earlier = (pose[:, :-1] - last[:, None]).permute(0, 2, 1, 3).flatten(2)   # (B, N, 3 (T - 1))
        return torch.cat([last, earlier], dim=-1)

    def energy(self, pose: torch.Tensor, object_points: torch.Tensor | None = None,
               object_token: torch.Tensor | None = None) -> torch.Tensor:
        out = self.predict(pose, object_points, object_token)
        return out.pow(2).flatten(1).sum(-1) if self.config.kind == "offset" else out.pow(2)

    def forward(self, pose: torch.Tensor, target: torch.Tensor, object_points: torch.Tensor) -> torch.Tensor:
        """The training loss (so DDP can wrap the field); see ``loss``."""
        return self.loss(pose, target, object_points)

    def loss(self, pose: torch.Tensor, target: torch.Tensor, object_points: torch.Tensor) -> torch.Tensor:
        """The paper's L1 on the offset (target = Y - X, (B, 23, 3)); for the distance
        ablation, L1 on ||Y - X||."""
        out = self.predict(pose, object_points)
        if self.config.kind == "offset":
            return (out - target).abs().mean()
        return (out - target.flatten(1).norm(dim=-1)).abs().mean()


def person_frame(pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, N, 3) a pose (the 23 pose points first) -> its own frame: origin (B, 3) on the
    floor under the root, and R (B, 3, 3) whose columns are the person's rightward axis,
    facing direction and up, in the pose's frame (points into it: (p - origin) @ R; our
    rest pose faces +y with its right hip at +x). The heading is the hips' (right hip
    minus left hip, turned a quarter about z)."""
    from core.skeleton import JOINT_INDEX

    root = pose[:, ROOT_POINT]
    origin = torch.stack([root[:, 0], root[:, 1], torch.zeros_like(root[:, 0])], dim=-1)
    across = pose[:, JOINT_INDEX["right_hip"]] - pose[:, JOINT_INDEX["left_hip"]]
    across = torch.stack([across[:, 0], across[:, 1], torch.zeros_like(across[:, 0])], dim=-1)
    across = across / across.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    up = torch.zeros_like(across)
    up[:, 2] = 1.0
    facing = torch.cross(up, across, dim=-1)
    return origin, torch.stack([across, facing, up], dim=-1)


def nearest_surface_vector(pose: torch.Tensor, object_points: torch.Tensor) -> torch.Tensor:
    """(B, N, 3) pose points, (B, P, 3) object points -> (B, N, 3) the vector from each
    pose point to its nearest object point.

    Why: the global object token says what the object is, but whether a pose rests on
    it is local (the pelvis a hand's width over the seat, the hands at the box's sides);
    with this vector the field reads that directly and the same rule holds for seats it
    has not seen. Differentiable in the pose (the nearest point is held fixed)."""
    points = object_points.to(pose.dtype)
    idx = torch.cdist(pose, points).argmin(dim=-1)                          # (B, N) of P
    nearest = torch.gather(points, 1, idx[..., None].expand(-1, -1, 3))
    return nearest - pose


class NearestAnchorField(nn.Module):
    """Non-parametric ablation: offset to the nearest anchor pose (object frame).

    anchors: (A, 23, 3) valid interaction poses in their objects' canonical frames.
    The object points are ignored (the anchors already sit on objects of the kind).
    """

    def __init__(self, anchors: torch.Tensor):
        super().__init__()
        self.register_buffer("anchors", torch.as_tensor(anchors).float())
        self.config = None

    def encode_object(self, object_points: torch.Tensor) -> torch.Tensor:
        return object_points.new_zeros(object_points.shape[0], 1)

    def predict(self, pose: torch.Tensor, object_points=None, object_token=None) -> torch.Tensor:
        d = torch.cdist(pose.detach().flatten(1), self.anchors.to(pose.dtype).flatten(1))
        nearest = self.anchors.to(pose.dtype)[d.argmin(dim=1)]
        return nearest - pose

    def energy(self, pose: torch.Tensor, object_points=None, object_token=None) -> torch.Tensor:
        return self.predict(pose).pow(2).flatten(1).sum(-1)

"""The object-conditioned denoiser M_theta: a transformer encoder that predicts x0.

Tokens (``DenoiserConfig.patch`` consecutive poses per token, see below):

    [step k] [object points] [R_o] [body shape] [start pose] [pose tokens ...]

* step k: Fourier features of k / K through a 2-layer MLP;
* object points: a small PointNet (shared MLP, max-pool) over the object's surface
  points in its canonical frame;
* R_o: the top three rows of the 4x4 object pose through a 3-layer MLP;
* body shape: the 21 bone lengths through a 2-layer MLP;
* start pose: the normalised first pose state through a linear layer;
* pose tokens: ``patch`` normalised pose states (patch x 336 numbers) per token.

**Patching (a CPU choice).** The paper spends one token per pose (150 + 5 tokens). Here
a token carries ``patch`` consecutive poses: the shipped models use 5 (30 + 5 tokens,
about 4.4x fewer), which is what lets 10 guided candidates run in under a second on 2
cores and a training step take about 1 s. Every pose is still predicted (the output layer un-patches), so
nothing is interpolated.

The model predicts the clean, *normalised* motion x0; ``loss`` is the paper's L2.
Classifier-free guidance: the object tokens (points and R_o) are replaced by learned
"null" tokens for a random ``cond_dropout`` share of the training batch; body shape and
start pose are always given (they describe the character, not the task).

Motions shorter than 150 frames are padded with their last frame before they get here
(``core.factory.data.standin``; issue 4's shards are always 150 frames).

The per-channel normalisation statistics live in the module as buffers, so a saved
state dict is the whole model.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass

import torch
from torch import nn

from core.diffusion.schedule import NoiseSchedule
from core.diffusion.conditions import Conditions
from core.motion.pose_state import STATE_SIZE


@dataclass(frozen=True)
class DenoiserConfig:
    """Hyper-parameters; saved as JSON next to the weights."""

    frames: int = 150
    state_size: int = STATE_SIZE
    patch: int = 3
    d_model: int = 192
    layers: int = 4
    heads: int = 4
    ff_mult: int = 2
    dropout: float = 0.1
    fourier_features: int = 32
    cond_dropout: float = 0.1
    num_train_steps: int = 1000

    def __post_init__(self):
        if self.frames % self.patch:
            raise ValueError(f"frames ({self.frames}) must be a multiple of patch ({self.patch})")

    @property
    def tokens(self) -> int:
        return self.frames // self.patch

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "DenoiserConfig":
        return cls(**json.loads(text))

    def save(self, path: str | os.PathLike) -> None:
        with open(path, "w") as f:
            f.write(self.to_json() + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DenoiserConfig":
        with open(path) as f:
            return cls.from_json(f.read())


def fourier_features(t: torch.Tensor, count: int) -> torch.Tensor:
    """(B,) values in [0, 1] -> (B, 2 * count) sin/cos at geometric frequencies."""
    freqs = torch.exp(torch.linspace(0.0, math.log(1000.0), count, dtype=t.dtype, device=t.device))
    angle = t[:, None] * freqs[None] * math.pi
    return torch.cat([angle.sin(), angle.cos()], dim=-1)


class PointNet(nn.Module):
    """(B, P, 3) -> (B, d): shared per-point MLP, max-pool, linear."""

    def __init__(self, d: int):
        super().__init__()
        self.point_mlp = nn.Sequential(nn.Linear(3, 64), nn.GELU(), nn.Linear(64, 128), nn.GELU(), nn.Linear(128, d))
        self.out = nn.Sequential(nn.GELU(), nn.Linear(d, d))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.out(self.point_mlp(points).amax(dim=1))


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.GELU()]
    return nn.Sequential(*layers[:-1])


@dataclass(frozen=True)
class EncodedConditions:
    """The condition tokens that do not change over the sampling loop.

    object: (B, 2, d) point-cloud and R_o tokens; character: (B, 2, d) body shape and
    start pose tokens.
    """

    object: torch.Tensor
    character: torch.Tensor


class Denoiser(nn.Module):
    """x_t (B, F, 336) normalised, k (B,) -> x0_hat (B, F, 336) normalised."""

    def __init__(self, config: DenoiserConfig, mean=None, std=None):
        super().__init__()
        self.config = config
        d = config.d_model
        self.register_buffer("state_mean", torch.zeros(config.state_size) if mean is None else torch.as_tensor(mean).float())
        self.register_buffer("state_std", torch.ones(config.state_size) if std is None else torch.as_tensor(std).float())
        self.step_mlp = _mlp([2 * config.fourier_features, d, d])
        self.points = PointNet(d)
        self.object_pose_mlp = _mlp([12, d, d, d])
        self.body_mlp = _mlp([21, d, d])
        self.start_in = nn.Linear(config.state_size, d)
        self.null_object = nn.Parameter(torch.zeros(2, d))
        self.pose_in = nn.Linear(config.patch * config.state_size, d)
        self.position = nn.Parameter(torch.randn(config.tokens + 5, d) * 0.02)
        layer = nn.TransformerEncoderLayer(
            d, config.heads, config.ff_mult * d, config.dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.pose_out = nn.Linear(d, config.patch * config.state_size)

    # -- normalisation ---------------------------------------------------------------
    def normalize(self, states: torch.Tensor) -> torch.Tensor:
        return (states - self.state_mean) / self.state_std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        # one fused pass (measured 10x faster on a CPU than a multiply and an add, each
        # broadcasting the (336,) statistics): the guidance denormalises every iteration
        return torch.addcmul(self.state_mean.to(x.dtype), x, self.state_std.to(x.dtype))

    # -- conditions ------------------------------------------------------------------
    def encode_conditions(self, conditions: Conditions) -> EncodedConditions:
        c = conditions
        pose12 = c.object_pose[:, :3, :].reshape(c.batch_size, 12)
        obj = torch.stack([self.points(c.object_points), self.object_pose_mlp(pose12)], dim=1)
        character = torch.stack([self.body_mlp(c.bone_lengths), self.start_in(self.normalize(c.start_pose))], dim=1)
        return EncodedConditions(obj, character)

    def forward_encoded(
        self, x_t: torch.Tensor, k: torch.Tensor, encoded: EncodedConditions, drop_object: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The denoiser with pre-encoded conditions.

        drop_object: (B,) bool, True where the object tokens are replaced by the null
        tokens (unconditional for classifier-free guidance); None keeps them all.
        """
        cfg = self.config
        b = x_t.shape[0]
        step = self.step_mlp(fourier_features(k.to(x_t.dtype) / cfg.num_train_steps, cfg.fourier_features))
        obj = encoded.object
        if drop_object is not None:
            obj = torch.where(drop_object[:, None, None], self.null_object.expand_as(obj), obj)
        poses = self.pose_in(x_t.reshape(b, cfg.tokens, cfg.patch * cfg.state_size))
        tokens = torch.cat([step[:, None], obj, encoded.character, poses], dim=1) + self.position
        h = self.norm(self.encoder(tokens))[:, 5:]
        return self.pose_out(h).reshape(b, cfg.frames, cfg.state_size)

    def forward(
        self, x_t: torch.Tensor, k: torch.Tensor, conditions: Conditions, drop_object: torch.Tensor | None = None
    ) -> torch.Tensor:
        return self.forward_encoded(x_t, k, self.encode_conditions(conditions), drop_object)


def denoiser_loss(model: Denoiser, x0: torch.Tensor, k: torch.Tensor, noise: torch.Tensor, schedule: NoiseSchedule,
                  conditions: Conditions, drop_object: torch.Tensor) -> torch.Tensor:
    """The paper's L2 loss ||M(x_k, k, C) - x0||^2 (mean over every number).

    x0: (B, F, 336) normalised clean motions; k: (B,) steps in [0, K); noise like x0;
    drop_object: (B,) bool, the classifier-free-guidance dropout draw.
    """
    x_t = schedule.add_noise(x0, noise, k)
    return (model(x_t, k, conditions, drop_object) - x0).pow(2).mean()

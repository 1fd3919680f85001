"""The HuMoR-style conditional VAE, one time-reversed step at a time.

All in normalised units (``mean`` / ``std`` buffers, saved with the weights):

    prior    p(z | x_t)            MLP(x_t)          -> mean, log-variance   (latent,)
    encoder  q(z | x_t, x_{t-1})   MLP(x_t, x_{t-1}) -> mean, log-variance
    decoder  MLP(x_t, z) -> residual d (336,) and contact logits (4,);
             x_{t-1} = x_t + d

"Previous" is time-reversed: x_{t-1} is the pose one frame *earlier* in real time; the
model is trained on clips played backwards (``data.py``). x_t and x_{t-1} are both in
x_t's canonical frame (``frames.py``).
"""

from __future__ import annotations

import torch
from torch import nn

from core.factory.prior.humor.config import HumorConfig

LOGVAR_RANGE = (-10.0, 5.0)   # keeps exp(logvar) finite early in training


def _mlp(inp: int, hidden: int, out: int, layers: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    width = inp
    for _ in range(layers):
        mods += [nn.Linear(width, hidden), nn.GELU()]
        width = hidden
    mods.append(nn.Linear(width, out))
    return nn.Sequential(*mods)


class HumorVAE(nn.Module):
    def __init__(self, config: HumorConfig, mean=None, std=None):
        super().__init__()
        self.config = config
        d, h, z, n = config.state_size, config.hidden, config.latent, config.layers
        self.prior_net = _mlp(d, h, 2 * z, n)
        self.encoder_net = _mlp(2 * d, h, 2 * z, n)
        self.decoder_net = _mlp(d + z, h, d + config.contacts, n)
        # Start as "the previous pose is the current one": rollouts of an untrained model
        # stay put instead of exploding.
        nn.init.zeros_(self.decoder_net[-1].weight)
        nn.init.zeros_(self.decoder_net[-1].bias)
        self.register_buffer("mean", torch.zeros(d) if mean is None else torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.ones(d) if std is None else torch.as_tensor(std, dtype=torch.float32))

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """(..., 336) metres/radians -> normalised."""
        return (x - self.mean) / self.std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean

    @staticmethod
    def _split(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, logvar = out.chunk(2, dim=-1)
        return mu, logvar.clamp(*LOGVAR_RANGE)

    def prior(self, xn: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, 336) normalised x_t -> mean, log-variance (N, latent) of p(z | x_t)."""
        return self._split(self.prior_net(xn))

    def posterior(self, xn: torch.Tensor, yn: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x_t, x_{t-1} (N, 336) normalised -> mean, log-variance of q(z | x_t, x_{t-1})."""
        return self._split(self.encoder_net(torch.cat([xn, yn], -1)))

    def decode(self, xn: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x_t (N, 336) normalised, z (N, latent) -> x_{t-1} normalised (N, 336), contact logits (N, 4)."""
        out = self.decoder_net(torch.cat([xn, z], -1))
        d = self.config.state_size
        return xn + out[:, :d], out[:, d:]


def gaussian_kl(mu_q, logvar_q, mu_p, logvar_p) -> torch.Tensor:
    """KL(q || p) of diagonal Gaussians, summed over the last axis: (N, Z) -> (N,)."""
    return 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) / logvar_p.exp() - 1.0).sum(-1)


def gaussian_log_density(z, mu, logvar) -> torch.Tensor:
    """log N(z; mu, exp(logvar)) summed over the last axis: (N, Z) -> (N,)."""
    return -0.5 * (logvar + (z - mu) ** 2 / logvar.exp() + torch.log(torch.tensor(2.0 * torch.pi))).sum(-1)

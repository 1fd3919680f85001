"""The autoregressive loop, for training (scheduled sampling) and for sampling.

Every step: take the current pose b and the one before it a (in the model's time, i.e.
a is one real frame *later*), express both in b's canonical frame, build the state x_t
by FK (``frames.state_from_pair``), predict x_{t-1}, and turn the prediction back into a
pose: the rotations from its 6D channel (Gram-Schmidt), the root's floor position
integrated from its root velocity, its height from the root channel. That pose -- not
the predicted positions channel -- is what is fed back, so the next state's positions
and velocities are recomputed by FK on the rollout's skeleton and bone lengths never
drift (HuMoR's "Qual" variant).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from core.motion.pose_state import LAYOUT, rotations_from_pose_state
from core.factory.prior.humor.config import HumorTrainConfig
from core.factory.prior.humor.data import Window
from core.factory.prior.humor.frames import frame_of, state_from_pair, to_local, to_world
from core.factory.prior.humor.model import HumorVAE, gaussian_kl, gaussian_log_density
from core.skeleton import NUM_JOINTS, forward_kinematics


def pose_from_prediction(y: torch.Tensor, x: torch.Tensor, fps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Predicted state y and input state x (N, 336), metres, in x's frame ->
    local rotations (N, 22, 3, 3) and root (N, 3): xy = x's root + y's root velocity / fps."""
    rot = rotations_from_pose_state(y)
    xy = x[:, LAYOUT.root][:, :2] + y[:, LAYOUT.root_velocity][:, :2] / fps
    return rot, torch.cat([xy, y[:, LAYOUT.root][:, 2:]], -1)


def consistency_terms(y: torch.Tensor, x: torch.Tensor, offsets: torch.Tensor, fps: float):
    """HuMoR's consistency losses on a prediction y given input x (N, 336), metres:

    joints    mean squared distance (m^2) between the positions channel and FK of the
              predicted rotations from the integrated root;
    velocity  mean squared error (in metres per frame, squared) between the velocity
              channels (joints, root) and the finite differences of the predicted
              positions / root from x's.
    """
    n = y.shape[0]
    rot, root = pose_from_prediction(y, x, fps)
    fk, _ = forward_kinematics(rot, root, offsets)
    pos_y = y[:, LAYOUT.positions].reshape(n, NUM_JOINTS, 3)
    pos_x = x[:, LAYOUT.positions].reshape(n, NUM_JOINTS, 3)
    joints = ((fk - pos_y) ** 2).sum(-1).mean()
    vel = y[:, LAYOUT.velocities].reshape(n, NUM_JOINTS, 3) / fps
    root_vel = y[:, LAYOUT.root_velocity] / fps
    velocity = ((vel - (pos_y - pos_x)) ** 2).sum(-1).mean() + \
        ((root_vel - (y[:, LAYOUT.root] - x[:, LAYOUT.root])) ** 2).sum(-1).mean()
    return joints, velocity


def _local_states(rot_a, root_a, rot_b, root_b, offsets, fps, extra=None):
    """x_t of pose b (and optionally the state of ``extra`` = (rot_c, root_c, rot_d,
    root_d), the pair c -> d) in b's frame. Returns yaw, origin, x, extra state."""
    yaw, origin = frame_of(rot_b, root_b, offsets)
    rots = [rot_a, rot_b] + ([extra[0], extra[2]] if extra else [])
    roots = [root_a, root_b] + ([extra[1], extra[3]] if extra else [])
    rot_l, root_l = to_local(torch.stack(rots, 1), torch.stack(roots, 1), yaw, origin)
    if extra is None:
        return yaw, origin, state_from_pair(rot_l[:, 0], root_l[:, 0], rot_l[:, 1], root_l[:, 1], offsets, fps), None
    # one FK call for both pairs (Python overhead dominates at these sizes)
    both = state_from_pair(torch.cat([rot_l[:, 0], rot_l[:, 2]]), torch.cat([root_l[:, 0], root_l[:, 2]]),
                           torch.cat([rot_l[:, 1], rot_l[:, 3]]), torch.cat([root_l[:, 1], root_l[:, 3]]),
                           torch.cat([offsets, offsets]), fps)
    n = rot_a.shape[0]
    return yaw, origin, both[:n], both[n:]


def training_rollout(model: HumorVAE, window: Window, feed: torch.Tensor, eps: torch.Tensor,
                     config: HumorTrainConfig, kl_weight: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """HuMoR's training objective over a window with scheduled sampling.

    Args:
        window: L + 2 reversed frames per row (``data.Window``).
        feed: (N, L) bool, True where step k's input is the model's own previous
            prediction instead of the ground truth (step 0 always starts from data).
        eps: (N, L, latent) standard normal noise of the reparameterisation.
    Returns:
        the total loss and its parts (each a mean over steps and rows).
    The targets are the ground-truth states expressed in the frame of the (possibly
    predicted) input, so a drifting rollout is pulled back onto the real path.
    """
    fps = model.config.fps
    steps = window.rot.shape[1] - 2
    off = window.offsets
    rot_a, root_a, rot_b, root_b = window.rot[:, 0], window.root[:, 0], window.rot[:, 1], window.root[:, 1]
    parts = {k: 0.0 for k in ("recon", "kl", "contact", "joints", "velocity")}
    for k in range(1, steps + 1):
        gt = (window.rot[:, k], window.root[:, k], window.rot[:, k + 1], window.root[:, k + 1])
        yaw, origin, x, y = _local_states(rot_a, root_a, rot_b, root_b, off, fps, gt)
        xn, yn = model.normalize(x), model.normalize(y)
        mu_p, lv_p = model.prior(xn)
        mu_q, lv_q = model.posterior(xn, yn)
        z = mu_q + (0.5 * lv_q).exp() * eps[:, k - 1]
        yhat_n, logits = model.decode(xn, z)
        yhat = model.denormalize(yhat_n)
        joints, velocity = consistency_terms(yhat, x, off, fps)
        parts["recon"] = parts["recon"] + ((yhat_n - yn) ** 2).mean()
        parts["kl"] = parts["kl"] + gaussian_kl(mu_q, lv_q, mu_p, lv_p).mean()
        parts["contact"] = parts["contact"] + F.binary_cross_entropy_with_logits(logits, window.contacts[:, k + 1])
        parts["joints"] = parts["joints"] + joints
        parts["velocity"] = parts["velocity"] + velocity
        if k == steps:
            break
        pred = yhat.detach() if config.detach_feedback else yhat
        rot_p, root_p = to_world(*pose_from_prediction(pred, x, fps), yaw, origin)
        use = feed[:, k]
        rot_n = torch.where(use[:, None, None, None], rot_p, gt[2])
        root_n = torch.where(use[:, None], root_p, gt[3])
        rot_a, root_a, rot_b, root_b = rot_b, root_b, rot_n, root_n
    parts = {k: v / steps for k, v in parts.items()}
    total = (parts["recon"] + kl_weight * parts["kl"] + config.contact_weight * parts["contact"]
             + config.joint_consistency_weight * parts["joints"]
             + config.velocity_consistency_weight * parts["velocity"])
    return total, parts


@torch.no_grad()
def sample_rollout(model: HumorVAE, rot_a, root_a, rot_b, root_b, offsets, steps: int,
                   generator: torch.Generator):
    """Roll the prior out ``steps`` steps back in time from pose b (a: the pose one real
    frame later, for the velocities; pass b again for a standstill).

    Args: rot_* (N, 22, 3, 3), root_* (N, 3) world; offsets (N, 22, 3).
    Returns:
        rot (N, steps, 22, 3, 3), root (N, steps, 3): step s is s + 1 frames before b;
        log_prior (N,): sum over steps of log p(z_s | x_s) of the drawn latents;
        contacts (N, steps, 4): predicted contact probabilities.
    """
    fps = model.config.fps
    dev = model.mean.device
    out_rot, out_root, out_c = [], [], []
    log_prior = torch.zeros(rot_b.shape[0], device=dev)
    for _ in range(steps):
        yaw, origin, x, _ = _local_states(rot_a, root_a, rot_b, root_b, offsets, fps)
        xn = model.normalize(x)
        mu_p, lv_p = model.prior(xn)
        noise = torch.randn(mu_p.shape, generator=generator).to(dev)
        z = mu_p + (0.5 * lv_p).exp() * noise
        log_prior = log_prior + gaussian_log_density(z, mu_p, lv_p)
        yhat_n, logits = model.decode(xn, z)
        rot_n, root_n = to_world(*pose_from_prediction(model.denormalize(yhat_n), x, fps), yaw, origin)
        out_rot.append(rot_n)
        out_root.append(root_n)
        out_c.append(torch.sigmoid(logits))
        rot_a, root_a, rot_b, root_b = rot_b, root_b, rot_n, root_n
    return torch.stack(out_rot, 1), torch.stack(out_root, 1), log_prior, torch.stack(out_c, 1)

"""Time-reversed motion models: given the earliest poses of a motion, propose what came
before. Two models share one interface (:class:`core.factory.prior.base.ReverseMotionModel`):
reverse motion matching over the real CMU clips (``matching``), the default, and a
HuMoR-style reverse-time conditional VAE (``humor``; not yet trained to a default)."""

from core.factory.prior.base import PoseHistory, Proposal, ReverseMotionModel, TrajectoryGoal

__all__ = ["PoseHistory", "Proposal", "ReverseMotionModel", "TrajectoryGoal"]

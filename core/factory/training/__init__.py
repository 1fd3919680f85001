"""core/factory/training."""

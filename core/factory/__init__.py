"""core/factory."""

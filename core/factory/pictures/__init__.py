"""core/factory/pictures."""

"""core/factory/mocap."""

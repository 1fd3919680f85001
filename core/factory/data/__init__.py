"""Interaction datasets: the shard format that rollouts write and the models read."""

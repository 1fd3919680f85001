"""Evaluation: seeded test scenes and the metrics protocol of ``python -m core eval``."""

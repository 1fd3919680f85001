"""Interaction fields read from a weights folder (the learned field and its ablations)."""

from __future__ import annotations

import os

from core.errors import WeightsError
from core.field.model import FieldConfig, InteractionField, NearestAnchorField
from core.weights_store import build_module, read_component


def load_field(directory: str | os.PathLike, name: str = "field"):
    meta, state = read_component(directory, name)
    if meta.get("component") == "nearest_anchor_field":
        if "anchors" not in state:
            raise WeightsError(f"{name} in {directory} has no anchors")
        return NearestAnchorField(state["anchors"]).eval()
    return build_module(meta, state, directory, name, "field", "an interaction field",
                        lambda config: InteractionField(FieldConfig(**config)))

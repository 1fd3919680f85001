"""Interaction fields read from a weights folder (the learned field and its ablations)."""

from __future__ import annotations

import os

from core.errors import WeightsError
from core.field.model import FieldConfig, InteractionField, NearestAnchorField
from core.weights_store import load_state, read_component


def load_field(directory: str | os.PathLike, name: str = "field"):
    meta, state = read_component(directory, name)
    if meta.get("component") == "nearest_anchor_field":
        if "anchors" not in state:
            raise WeightsError(f"{name} in {directory} has no anchors")
        return NearestAnchorField(state["anchors"]).eval()
    if meta.get("component") != "field":
        raise WeightsError(f"{name} in {directory} is a {meta.get('component')!r}, not an interaction field")
    try:
        field = InteractionField(FieldConfig(**meta["config"]))
    except (TypeError, ValueError) as exc:
        raise WeightsError(f"the config of {name} in {directory} is not a field config: {exc}") from exc
    load_state(field, state, directory, name)
    return field.eval()

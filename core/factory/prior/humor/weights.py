"""Saving and loading the CVAE with the project's weights format
(``core.weights_store``): NAME.pt (state dict, normalisation buffers included),
NAME.json (component "humor_vae" + the frozen ``HumorConfig``), the sha256 in
hashes.json, checked before loading."""

from __future__ import annotations

import os
from pathlib import Path

from core.weights_store import read_component, save_component
from core.errors import WeightsError
from core.factory.prior.humor.config import HumorConfig
from core.factory.prior.humor.model import HumorVAE

COMPONENT = "humor_vae"
DEFAULT_NAME = "humor"


def save_humor(directory: str | os.PathLike, model: HumorVAE, name: str = DEFAULT_NAME) -> Path:
    return save_component(directory, name, model, COMPONENT, model.config)


def load_humor(directory: str | os.PathLike, name: str = DEFAULT_NAME) -> HumorVAE:
    meta, state = read_component(directory, name)
    if meta.get("component") != COMPONENT:
        raise WeightsError(f"{name} in {directory} is a {meta.get('component')!r}, not a {COMPONENT}")
    try:
        model = HumorVAE(HumorConfig(**meta["config"]))
        model.load_state_dict(state)
    except (TypeError, RuntimeError, KeyError) as exc:
        raise WeightsError(f"weights {name} in {directory} do not fit their config: {exc}") from exc
    model.requires_grad_(False)
    return model.eval()

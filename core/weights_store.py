"""Saving and loading model components: weights + config JSON + recorded sha256.

The weights store, for every component (the denoiser: ``core.diffusion.weights``; the
field: ``core.field.weights``; the factory's reverse-time CVAE).

A weights folder (e.g. ``core/weights/sit/``) holds, per component NAME:

    NAME.pt      the state dict (``torch.save``), loaded with ``weights_only=True``
    NAME.json    {"component": "denoiser" | "field" | ..., "config": {...}}: the frozen
                 config dataclass, so the module can be rebuilt without code guesses
                 (plus any extra entries the component saves, e.g. the denoiser's
                 noise schedule)
and one ``hashes.json`` mapping every NAME.pt to its sha256. Loading checks the hash
first: a tampered, truncated or swapped file is a ``WeightsError`` that says so.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path

import torch

from core.errors import WeightsError

HASHES = "hashes.json"


def sha256_file(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _read_hashes(directory: Path) -> dict[str, str]:
    path = directory / HASHES
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise WeightsError(f"the weights hash list {path} is unreadable: {exc}") from exc


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def save_component(directory: str | os.PathLike, name: str, module: torch.nn.Module, component: str, config,
                   extra: dict | None = None) -> Path:
    """Write NAME.pt, NAME.json and record the hash. ``config`` is a dataclass or None;
    ``extra``: more JSON entries for NAME.json (e.g. ``{"schedule": {...}}``)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}.pt"
    tmp = path.with_name(path.name + ".tmp")
    state = {k: v.detach().clone().contiguous() for k, v in module.state_dict().items()}
    torch.save(state, tmp)
    os.replace(tmp, path)
    meta = {"component": component, "config": asdict(config) if config is not None else None, **(extra or {})}
    _atomic_write_text(directory / f"{name}.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")
    hashes = _read_hashes(directory)
    hashes[path.name] = sha256_file(path)
    _atomic_write_text(directory / HASHES, json.dumps(hashes, indent=2, sort_keys=True) + "\n")
    return path


def read_component(directory: str | os.PathLike, name: str) -> tuple[dict, dict[str, torch.Tensor]]:
    """(metadata, state dict) of a component, after checking its recorded sha256."""
    directory = Path(directory)
    path = directory / f"{name}.pt"
    meta_path = directory / f"{name}.json"
    if not path.exists() or not meta_path.exists():
        raise WeightsError(f"no weights {name!r} in {directory} (expected {path.name} and {meta_path.name})")
    expected = _read_hashes(directory).get(path.name)
    if expected is None:
        raise WeightsError(f"{path} has no recorded sha256 in {directory / HASHES}; refusing to load it")
    actual = sha256_file(path)
    if actual != expected:
        raise WeightsError(
            f"{path} does not match its recorded sha256 (file {actual[:12]}..., recorded {expected[:12]}...): "
            "it is truncated, corrupted or was replaced. Reinstall the extension or retrain the weights."
        )
    try:
        meta = json.loads(meta_path.read_text())
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # any unreadable file is the same user error
        raise WeightsError(f"cannot read weights {path}: {exc}") from exc
    if not isinstance(state, dict):
        raise WeightsError(f"{path} does not hold a state dict")
    return meta, state


def recorded_sha256(directory: str | os.PathLike, filename: str) -> str | None:
    """The sha256 ``hashes.json`` records for ``filename`` (None where it records none)."""
    return _read_hashes(Path(directory)).get(filename)


def read_metadata(directory: str | os.PathLike, name: str) -> dict:
    """NAME.json of a component (its config and extra entries), without the weights."""
    path = Path(directory) / f"{name}.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise WeightsError(f"cannot read {path}: {exc}") from exc
    if not isinstance(meta, dict):
        raise WeightsError(f"{path} does not hold a component description")
    return meta


def load_state(module: torch.nn.Module, state: dict, directory, name: str) -> None:
    try:
        module.load_state_dict(state)
    except (RuntimeError, KeyError) as exc:
        raise WeightsError(f"weights {name} in {directory} do not fit their config: {exc}") from exc
    module.requires_grad_(False)


def load_module(directory: str | os.PathLike, name: str, component: str, what: str, build) -> torch.nn.Module:
    """Read component ``name`` (its hash checked), check it is a ``component``, rebuild it
    with ``build(config dict)`` and load its weights; frozen, in eval mode. ``what``
    names the component in messages ("a denoiser")."""
    return build_module(*read_component(directory, name), directory, name, component, what, build)


def build_module(meta: dict, state: dict, directory, name: str, component: str, what: str, build) -> torch.nn.Module:
    """``load_module`` on a component already read (``read_component``)."""
    if meta.get("component") != component:
        raise WeightsError(f"{name} in {directory} is a {meta.get('component')!r}, not {what}")
    try:
        module = build(meta["config"])
    except (TypeError, ValueError, KeyError) as exc:
        raise WeightsError(f"the config of {name} in {directory} is not the config of {what}: {exc}") from exc
    load_state(module, state, directory, name)
    return module.eval()

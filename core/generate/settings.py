"""The one settings class of the generation path, saved with the weights as
``defaults.json``; a request's fields override it."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from core.errors import WeightsError
from core.generate.request import DEFAULT_START_DISTANCE_M, GenerationRequest
from core.guidance import ContactConfig, GuidanceConfig

SETTINGS_FILE = "defaults.json"


@dataclass(frozen=True)
class GenerationSettings:
    steps: int = 10                 # DDIM steps (ignored when ancestral)
    guidance: float = 1.0           # alpha, Polyak-scaled (core.guidance); 0 = unguided
    cfg: float = 1.0                # classifier-free guidance scale (1 = off)
    start_distance: float = DEFAULT_START_DISTANCE_M   # default start, metres in front of the object
    guidance_iterations: int = 3    # gradient steps on x0 per sampler step (core.guidance)
    anchor_weight: float = 0.0      # nearest-anchor field's energy added to the learned field's (core.guidance)
    contact_weight: float = 0.0     # ranking: penalty per m^2 of body-object gap in the last frame (core.guidance.contact)
    contact_tolerance: float = 0.01  # ranking: a gap this small (m) counts as touching
    gradient: str = "x0"            # "x0" (cheap) or "input" (the paper: through the denoiser)
    ancestral: bool = False         # the paper's 1000-step ancestral sampling
    settle_seat: bool = False       # finishing: lift a sit out of its seat (core.generate.seat; off: see finish.py)
    guidance_max_step: int = 1000   # guide only at training steps k <= this (the late, fine steps; 1000: every step)
    field_gradient: str = "exact"   # "exact": a field backward per guidance iteration; "offset": one field pass
                                    # per sampler step, its offset held as the target (core.guidance.config)

    def guidance_config(self) -> GuidanceConfig:
        return GuidanceConfig(alpha=self.guidance, gradient=self.gradient, iterations=self.guidance_iterations,
                              max_step=self.guidance_max_step, field_gradient=self.field_gradient)

    @classmethod
    def reference(cls, base: "GenerationSettings | None" = None) -> "GenerationSettings":
        """The paper's protocol on ``base`` (default: the dataclass defaults): 1000
        ancestral steps, the gradient through the denoiser at every step, the exact field
        gradient. The comparison every faster setting is measured against."""
        return replace(base or cls(), ancestral=True, gradient="input", guidance_max_step=1000,
                       field_gradient="exact")

    def contact(self) -> ContactConfig:
        return ContactConfig(self.contact_weight, self.contact_tolerance)

    def overridden_by(self, request: GenerationRequest) -> "GenerationSettings":
        """These settings with the request's non-None fields in their place."""
        given = {name: getattr(request, name) for name in ("steps", "guidance", "cfg", "gradient", "ancestral")}
        return replace(self, **{k: v for k, v in given.items() if v is not None})

    @classmethod
    def read(cls, folder: str | Path) -> "GenerationSettings":
        """``defaults.json`` of a weights folder (the dataclass defaults where absent)."""
        path = Path(folder) / SETTINGS_FILE
        if not path.exists():
            return cls()
        try:
            values = json.loads(path.read_text())
            known = {f.name for f in fields(cls)}
            unknown = set(values) - known
            if unknown:
                raise ValueError(f"unknown settings {sorted(unknown)} (known: {sorted(known)})")
            settings = cls(**values)
        except (OSError, ValueError, TypeError) as exc:
            raise WeightsError(f"{path} is not a valid settings file: {exc}") from exc
        for name, value in asdict(settings).items():
            if isinstance(value, float) and not math.isfinite(value):
                raise WeightsError(f"{path}: {name} must be a finite number, got {value}")
        return settings

    def write(self, folder: str | Path) -> None:
        (Path(folder) / SETTINGS_FILE).write_text(json.dumps(asdict(self), indent=2) + "\n")

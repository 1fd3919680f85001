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
    settle_seat: bool = True        # finishing: a sit put on its seat (core.generate.seat)
    jump_weight: float = 1000.0     # ranking: penalty per (m/frame)^2 of the fastest frame over jump_speed (core.generate.jumps)
    jump_speed: float = 2.4         # ranking: ... m/s of the joints' mean (8 cm per frame at 30 fps)
    smooth_s: float = 0.05          # the candidates smoothed in time, Gaussian sigma in s (core.generate.smooth; 0 = off)
    collision_weight: float = 1000.0  # ranking: penalty per m^2 of object inside the body on the approach (core.generate.collision)
    hands_weight: float = 0.0       # ranking, lift: penalty per m^2 of a wrist's gap to the object beyond
                                    # hands_tolerance, and for wrists on one side (core.generate.hands)
    hands_tolerance: float = 0.03   # ranking, lift: a wrist this close (m) to the object's surface holds it
    guidance_max_step: int = 1000   # guide only at training steps k <= this (the late, fine steps; 1000: every step)
    field_gradient: str = "exact"   # "exact": a field backward per guidance iteration; "offset": one field pass
                                    # per sampler step, its offset held as the target (core.guidance.config)
    distilled: bool = False         # sample with the folder's distilled denoiser (``denoiser_distilled``,
                                    # core.factory.training.distillation) on the timesteps it was distilled for,
                                    # where ``steps`` is their count; any other steps (or ancestral) run the
                                    # reference denoiser, the teacher
    distilled_steps: int = 0        # 0: the distilled denoiser takes every step of its plan; n: its first n
                                    # steps, then the teacher the rest of its own plan (n = 1 on 999, 333 from
                                    # 999, 666, 333, 0: the student's 999 -> 333, the teacher's 333 and 0)
    timesteps: tuple = ()           # the denoiser alone on these training steps (descending) where ``steps`` is
                                    # their count and no distilled plan applies; () or another count: evenly spaced

    def guidance_config(self) -> GuidanceConfig:
        return GuidanceConfig(alpha=self.guidance, gradient=self.gradient, iterations=self.guidance_iterations,
                              max_step=self.guidance_max_step, field_gradient=self.field_gradient)

    @classmethod
    def reference(cls, base: "GenerationSettings | None" = None) -> "GenerationSettings":
        """The paper's protocol on ``base`` (default: the dataclass defaults): 1000
        ancestral steps, the gradient through the denoiser at every step, the exact field
        gradient. The comparison every faster setting is measured against."""
        return replace(base or cls(), ancestral=True, gradient="input", guidance_max_step=1000,
                       field_gradient="exact", distilled=False)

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
        return settings.checked(path)

    def checked(self, where) -> "GenerationSettings":
        """These settings with every value of its field's type and in its range (ints
        given for floats become floats); WeightsError naming the file and the value."""
        from core.generate.limits import CFG_RANGE, GUIDANCE_RANGE, MAX_STEPS

        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            kind = f.type if isinstance(f.type, str) else f.type.__name__
            ok = {"bool": isinstance(value, bool), "int": isinstance(value, int) and not isinstance(value, bool),
                  "float": isinstance(value, (int, float)) and not isinstance(value, bool),
                  "str": isinstance(value, str)}.get(kind, True)
            if not ok:
                raise WeightsError(f"{where}: {f.name} must be {'a' if kind != 'int' else 'an'} {kind}, got {value!r}")
            if kind == "float":
                value = float(value)
                if not math.isfinite(value):
                    raise WeightsError(f"{where}: {f.name} must be a finite number, got {value}")
            out[f.name] = value
        try:
            out["timesteps"] = tuple(int(t) for t in out["timesteps"])
        except (TypeError, ValueError) as exc:
            raise WeightsError(f"{where}: timesteps must be a list of training steps, got {out['timesteps']!r}") from exc
        ts = out["timesteps"]
        if any(a <= b for a, b in zip(ts, ts[1:])) or any(not 0 <= t < 1000 for t in ts):
            raise WeightsError(f"{where}: timesteps must be descending training steps in 0..999, got {list(ts)}")
        ranges = {"steps": (1, MAX_STEPS), "guidance": GUIDANCE_RANGE, "cfg": CFG_RANGE, "guidance_iterations": (0, 100),
                  "start_distance": (0.0, 5.0), "distilled_steps": (0, 1000), "anchor_weight": (0.0, math.inf), "contact_weight": (0.0, math.inf),
                  "contact_tolerance": (0.0, 1.0), "smooth_s": (0.0, 0.5),
                  "jump_weight": (0.0, math.inf), "jump_speed": (0.1, 100.0),
                  "hands_weight": (0.0, math.inf), "hands_tolerance": (0.0, 1.0)}
        for name, (lo, hi) in ranges.items():
            if not lo <= out[name] <= hi:
                raise WeightsError(f"{where}: {name} must be between {lo} and {hi}, got {out[name]}")
        if out["gradient"] not in ("x0", "input"):
            raise WeightsError(f"{where}: gradient must be 'x0' or 'input', got {out['gradient']!r}")
        return replace(self, **out)

    def write(self, folder: str | Path) -> None:
        (Path(folder) / SETTINGS_FILE).write_text(json.dumps(asdict(self), indent=2) + "\n")

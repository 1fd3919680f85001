"""What a caller asks the generation path for, and what it gets back.

Frames: the mesh's coordinates are the world (metres, Z up). The object canonical frame
has its origin at the bottom centre of the mesh's bounding box, Z up and +Y out of the
object's front; ``front`` says which world direction that is ("+x", "-x", "+y", "-y"),
or "auto": read from the geometry (``core.objects.front``: a backrest decides; an
object with no back faces the person, from a long side where it is elongated), its
frame turned with the object's footprint, whatever the object's turn in the world. ``object_frame`` gives the object canonical frame outright (a (4, 4)
object -> world matrix, upright), for callers that know it (the evaluation's scenes).
The person starts at ``start_xy`` on the floor, facing ``facing_deg`` (degrees about
+Z, 0 = facing world +Y, 90 = facing -X).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.motion.motion import Motion

FRONTS = {"+y": (0.0, 1.0), "-x": (-1.0, 0.0), "-y": (0.0, -1.0), "+x": (1.0, 0.0)}
# The objects the models know are between these sizes (largest bounding-box side).
MIN_OBJECT_M, MAX_OBJECT_M = 0.05, 4.0
# The models learned approaches of at most this far.
MAX_START_DISTANCE_M = 5.0
DEFAULT_START_DISTANCE_M = 2.0


@dataclass(frozen=True)
class GenerationRequest:
    action: str                                   # "sit" or "lift"
    vertices: np.ndarray                          # (V, 3) world metres, Z up
    faces: np.ndarray                             # (T, 3)
    start_xy: tuple[float, float] | None = None   # default: in front of the object
    facing_deg: float | None = None               # default: facing the object
    bone_lengths: tuple[float, ...] | None = None  # 21 lengths; default: the mean CMU subject
    num_samples: int = 10
    seed: int = 0
    steps: int | None = None                      # None: the weights' settings (defaults.json)
    guidance: float | None = None                 # alpha; None: the weights' settings, 0 = off
    cfg: float | None = None                      # classifier-free guidance scale
    front: str = "auto"                           # "auto" | "+x" | "-x" | "+y" | "-y"
    gradient: str | None = None                   # "x0" (cheap) or "input" (the paper)
    ancestral: bool | None = None                 # the paper's 1000 ancestral steps
    weights_dir: str | None = None                # default: core/weights/<action>
    object_frame: np.ndarray | None = None        # (4, 4) object canonical -> world; overrides front
    skeleton_offsets: np.ndarray | None = None    # (22, 3) rest offsets; instead of bone_lengths
    start_state: np.ndarray | None = None         # (336,) first pose state (person canonical frame);
                                                  # default: the weights' standing start pose
    finish_feet: bool = True                      # finishing: seat, soles on the floor, planted feet (finish.py)


@dataclass(frozen=True)
class GenerationResult:
    """Candidates in the world frame (30 fps), their ranking scores (lower is better),
    the best one's index, each candidate's object front (its world direction: "+x" ...
    or "yaw N deg"; "given" for a request's ``object_frame``), and each candidate's
    guidance energy G alone
    (the ranking score is G plus the contact penalty where the weights rank so)."""

    motions: tuple[Motion, ...]
    scores: np.ndarray
    best: int
    fronts: tuple[str, ...]
    energies: np.ndarray
    world_from_objects: tuple[np.ndarray, ...] = ()   # per candidate: (4, 4) its object frame

    @property
    def best_motion(self) -> Motion:
        return self.motions[self.best]

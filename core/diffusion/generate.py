"""The one typed entry point the Blender add-on (and ``python -m core sample``) calls.

    request = GenerationRequest(action="sit", vertices=V, faces=T, start_xy=(2.0, -1.0), facing_deg=90.0)
    result = generate_interaction(request, progress=lambda done, total: True)
    result.motions[result.best]            # a Motion in the world frame, 30 fps

or, for a modal operator that runs a few sampler steps per timer tick::

    loop = generate_interaction_steps(request)
    ... next(loop) per step (SamplerStep) ...; StopIteration.value is the GenerationResult

Frames: the mesh's coordinates are the world (metres, Z up). The object canonical frame
has its origin at the bottom centre of the mesh's bounding box, Z up and +Y out of the
object's front; ``front`` says which world direction that is ("+x", "-x", "+y", "-y"),
or "auto": the candidates are spread over the four upright orientations and the
guidance score picks. The person starts at ``start_xy`` on the floor, facing
``facing_deg`` (degrees about +Z, 0 = facing world +Y, 90 = facing -X).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from core.diffusion.conditions import Conditions
from core.diffusion.sampler import SamplerStep, sample_guided_steps, run_to_end
from core.diffusion.schedule import SamplingPlan
from core.diffusion.standin_data import POINTS, sample_mesh_points
from core.errors import InputError, MeshError
from core.motion.canonical import FloorTransform
from core.motion.motion import Motion
from core.motion.pose_state import motion_from_pose_state, pose_state_from_motion
from core.skeleton import FOOT_JOINTS, Skeleton, forward_kinematics

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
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
    steps: int | None = None                      # None: the model's default (DDIM)
    guidance: float | None = None                 # alpha; None: the model's default, 0 = off
    cfg: float | None = None                      # classifier-free guidance scale
    front: str = "auto"                           # "auto" | "+x" | "-x" | "+y" | "-y"
    gradient: str = "x0"                          # "x0" (cheap) or "input" (the paper)
    ancestral: bool = False                       # the paper's 1000 ancestral steps
    weights_dir: str | None = None                # default: core/weights/<action>


@dataclass(frozen=True)
class GenerationResult:
    """Candidates in the world frame (30 fps), their guidance scores (lower is better),
    the best one's index, and each candidate's object front (world direction)."""

    motions: tuple[Motion, ...]
    scores: np.ndarray
    best: int
    fronts: tuple[str, ...]

    @property
    def best_motion(self) -> Motion:
        return self.motions[self.best]


# Defaults a model folder may override in defaults.json.
@dataclass(frozen=True)
class SamplingDefaults:
    steps: int = 10
    guidance: float = 1.0          # alpha, Polyak-scaled (core.guidance)
    cfg: float = 1.0
    start_distance: float = DEFAULT_START_DISTANCE_M   # default start, metres in front of the object
    guidance_iterations: int = 3   # gradient steps on x0 per sampler step
    anchor_weight: float = 0.0     # nearest-anchor field's energy added to the learned field's (core.guidance)
    contact_weight: float = 0.0    # ranking: penalty per m^2 of body-object gap in the last frame (core.guidance.contact)
    contact_tolerance: float = 0.01  # ranking: a gap this small (m) counts as touching

    def contact(self):
        from core.guidance.contact import ContactConfig

        return ContactConfig(self.contact_weight, self.contact_tolerance)


MEDOID_SAMPLE = 2000  # first poses compared pairwise for the default start pose


class StartPose(nn.Module):
    """The standing pose a generated motion starts from: (22, 3, 3) local rotations of a
    typical first frame of the training motions (root facing +Y) and its lowest foot
    joint's height. Saved as the ``start_pose`` component of a weights folder."""

    def __init__(self, rotations=None, foot_height=0.0):
        super().__init__()
        rot = torch.eye(3).repeat(22, 1, 1) if rotations is None else torch.as_tensor(rotations).float()
        self.register_buffer("rotations", rot)
        self.register_buffer("foot_height", torch.tensor(float(foot_height)))
        self.config = None

    @classmethod
    def from_shard(cls, shard) -> "StartPose":
        """The medoid of the training motions' first poses (by joint positions); of a
        seeded sample of ``MEDOID_SAMPLE`` of them for a large dataset (all pairs)."""
        n = len(shard)
        rows = np.arange(n)
        if n > MEDOID_SAMPLE:
            rows = np.sort(np.random.default_rng(0).choice(n, MEDOID_SAMPLE, replace=False))
        first = np.asarray(shard.states[rows, 0])
        pos = first[:, :66].reshape(len(rows), 22, 3)
        flat = pos.reshape(len(rows), -1)
        d = ((flat[:, None] - flat[None]) ** 2).sum(-1)
        i = int(np.argmin(d.sum(1)))
        from core.motion.pose_state import rotations_from_pose_state

        rot = rotations_from_pose_state(torch.from_numpy(first[i][None]).double())[0]
        return cls(rot.float(), float(pos[i, list(FOOT_JOINTS), 2].min()))

    def state(self, skeleton: Skeleton) -> torch.Tensor:
        """(336,) the start pose state for ``skeleton`` at the canonical origin."""
        rot = self.rotations.double()
        joints, _ = forward_kinematics(rot, torch.zeros(3, dtype=torch.float64), skeleton.offsets)
        root = torch.tensor([0.0, 0.0, float(self.foot_height) - float(joints[list(FOOT_JOINTS), 2].min())],
                            dtype=torch.float64)
        states = pose_state_from_motion(rot.expand(2, 22, 3, 3), root.expand(2, 3), skeleton.offsets, 30.0)
        return states[0].float()


@dataclass(frozen=True)
class InteractionModels:
    denoiser: nn.Module
    field: nn.Module
    start_pose: StartPose
    defaults: SamplingDefaults
    anchor_field: nn.Module | None = None   # the nearest-anchor field, when defaults.anchor_weight > 0

    def guidance(self, config):
        """The guidance object these weights ask for (``core.guidance.interaction_guidance``)."""
        from core.guidance import interaction_guidance

        return interaction_guidance(self.field, config, self.anchor_field, self.defaults.anchor_weight,
                                    contact=self.defaults.contact())


@functools.lru_cache(maxsize=4)
def load_models(action: str, weights_dir: str | None = None, field_name: str = "field") -> InteractionModels:
    """The denoiser, field and start pose of an action (hash-checked, cached)."""
    import json

    from core.diffusion.weights import load_denoiser, load_field, read_component

    if action not in ("sit", "lift"):
        raise InputError(f"action must be 'sit' or 'lift', got {action!r}")
    folder = Path(weights_dir) if weights_dir else WEIGHTS_DIR / action
    denoiser = load_denoiser(folder)
    field = load_field(folder, field_name)
    _, start_state = read_component(folder, "start_pose")
    start = StartPose(start_state["rotations"], float(start_state["foot_height"]))
    defaults = SamplingDefaults()
    if (folder / "defaults.json").exists():
        defaults = SamplingDefaults(**json.loads((folder / "defaults.json").read_text()))
    anchor_field = load_field(folder, "field_nearest_anchor") if defaults.anchor_weight > 0 else None
    return InteractionModels(denoiser, field, start, defaults, anchor_field)


@dataclass(frozen=True)
class PreparedScene:
    conditions: Conditions            # batch num_samples
    world_from_person: FloorTransform
    fronts: tuple[str, ...]
    skeleton: Skeleton


def object_frame_matrix(vertices: np.ndarray, front: str) -> np.ndarray:
    """(4, 4) object canonical -> world for a front direction (see module docstring)."""
    fx, fy = FRONTS[front]
    y = np.array([fx, fy, 0.0])
    x = np.cross(y, [0.0, 0.0, 1.0])
    rot = np.stack([x, y, [0.0, 0.0, 1.0]], axis=1)
    lo, hi = vertices.min(0), vertices.max(0)
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    return m


def check_mesh(vertices: np.ndarray, faces: np.ndarray) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 3 or faces.ndim != 2 or faces.shape[1] != 3 or not len(faces):
        raise MeshError("the object needs at least one triangle: vertices (V, 3) and faces (T, 3)")
    if not np.isfinite(vertices).all():
        raise MeshError("the object's vertices contain NaN or inf")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError("the object's faces index vertices that do not exist")
    size = float((vertices.max(0) - vertices.min(0)).max())
    if size > MAX_OBJECT_M:
        raise MeshError(
            f"the object is {size:.1f} m across: far bigger than a chair or a box ({MIN_OBJECT_M}-{MAX_OBJECT_M} m). "
            "Is it in centimetres or millimetres? Apply the scale (e.g. x0.01) so it is in metres."
        )
    if size < MIN_OBJECT_M:
        raise MeshError(
            f"the object is only {size * 100:.1f} cm across: far smaller than a chair or a box "
            f"({MIN_OBJECT_M}-{MAX_OBJECT_M} m). Is its scale wrong (e.g. in kilometres, or scaled down)?"
        )


def prepare_scene(request: GenerationRequest, models: InteractionModels) -> PreparedScene:
    vertices = np.asarray(request.vertices, dtype=np.float64)
    faces = np.asarray(request.faces, dtype=np.int64)
    check_mesh(vertices, faces)
    if request.front != "auto" and request.front not in FRONTS:
        raise InputError(f"front must be 'auto' or one of {sorted(FRONTS)}, got {request.front!r}")
    if request.num_samples < 1:
        raise InputError("num_samples must be at least 1")
    lo, hi = vertices.min(0), vertices.max(0)
    centre = (lo[:2] + hi[:2]) / 2
    if request.start_xy is None:
        away = np.array(FRONTS["-y" if request.front == "auto" else request.front])
        start = centre + away * (models.defaults.start_distance + float(np.linalg.norm(hi[:2] - lo[:2])) / 2)
    else:
        start = np.asarray(request.start_xy, dtype=np.float64)
    distance = float(np.linalg.norm(start - centre))
    if distance > MAX_START_DISTANCE_M:
        raise InputError(
            f"the character starts {distance:.1f} m from the object; the models learned approaches of at most "
            f"{MAX_START_DISTANCE_M:.0f} m. Move the character closer."
        )
    if request.facing_deg is None:
        to_obj = centre - start
        yaw = math.atan2(-to_obj[0], to_obj[1]) if np.linalg.norm(to_obj) > 1e-6 else 0.0
    else:
        yaw = math.radians(request.facing_deg)
    world_from_person = FloorTransform(yaw, (float(start[0]), float(start[1])))
    person_from_world = world_from_person.inverse().matrix()

    if request.bone_lengths is None:
        skeleton = Skeleton.template()
    else:
        if len(request.bone_lengths) != 21 or not all(0 <= b < 2.0 for b in request.bone_lengths):
            raise InputError("bone_lengths must be 21 lengths in metres (one per bone to joints 1..21)")
        skeleton = Skeleton.from_bone_lengths(np.asarray(request.bone_lengths))

    fronts = list(FRONTS) if request.front == "auto" else [request.front]
    # one surface sample (the costly part on a dense mesh: every triangle's area), seen
    # from each front's frame: the frames differ by a turn about the same origin
    world_points = sample_mesh_points(vertices, faces, POINTS, request.seed).astype(np.float64)
    per_front = {}
    for front in fronts:
        world_from_object = object_frame_matrix(vertices, front)
        points = ((world_points - world_from_object[:3, 3]) @ world_from_object[:3, :3]).astype(np.float32)
        per_front[front] = (torch.from_numpy(points), torch.from_numpy(person_from_world @ world_from_object).float())
    chosen = tuple(fronts[i % len(fronts)] for i in range(request.num_samples))
    start_state = models.start_pose.state(skeleton)
    n = request.num_samples
    conditions = Conditions(
        torch.stack([per_front[f][0] for f in chosen]),
        torch.stack([per_front[f][1] for f in chosen]),
        torch.tensor(skeleton.offsets, dtype=torch.float32).expand(n, 22, 3),
        start_state.expand(n, -1),
    )
    return PreparedScene(conditions, world_from_person, chosen, skeleton)


def motions_from_states(states: torch.Tensor, scene: PreparedScene, fps: float = 30.0) -> tuple[Motion, ...]:
    rot, root = motion_from_pose_state(states.double(), fps, torch.tensor(scene.skeleton.offsets, dtype=torch.float64))
    out = []
    for i in range(states.shape[0]):
        canonical = Motion.from_matrices(rot[i].numpy(), root[i].numpy(), scene.skeleton, fps)
        out.append(scene.world_from_person.apply_motion(canonical))
    return tuple(out)


def generate_interaction_steps(
    request: GenerationRequest, models: InteractionModels | None = None
) -> Generator[SamplerStep, None, GenerationResult]:
    """The stepping form: yields after every sampler step, returns the result."""
    from core.guidance import GuidanceConfig

    models = models or load_models(request.action, request.weights_dir)
    scene = prepare_scene(request, models)
    d = models.defaults
    if request.ancestral:
        plan = SamplingPlan.ancestral()
    else:
        plan = SamplingPlan.ddim(steps=request.steps or d.steps)
    alpha = d.guidance if request.guidance is None else request.guidance
    guidance = models.guidance(GuidanceConfig(alpha=alpha, gradient=request.gradient, iterations=d.guidance_iterations))
    generator = torch.Generator().manual_seed(request.seed)
    result = yield from sample_guided_steps(
        models.denoiser, scene.conditions, plan, guidance, d.cfg if request.cfg is None else request.cfg,
        request.num_samples, generator,
    )
    motions = motions_from_states(result.states, scene)
    return GenerationResult(motions, result.scores.numpy().astype(np.float64), result.best, scene.fronts)


def generate_interaction(
    request: GenerationRequest,
    progress: Callable[[int, int], bool | None] | None = None,
    models: InteractionModels | None = None,
) -> GenerationResult:
    """Generate candidates; ``progress(done, total)`` after every step, False cancels."""
    return run_to_end(generate_interaction_steps(request, models), progress)

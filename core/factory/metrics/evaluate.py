"""All metrics of one motion (``compute_metrics``) and the paper's table over many
(``summarize``)."""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

from core.body.capsules import BodyCapsules, fit_capsules
from core.body.skinning import skin
from core.body.template import DEFAULT_SHAPE, BodyShape, load_body_shape
from core.errors import InputError
from core.factory.metrics.anchors import AnchorSet, skeleton_distances
from core.factory.metrics.approach import approach_frames, check_action
from core.factory.metrics.foot_skate import foot_skating, sole_foot_skating
from core.factory.metrics.object_geometry import ObjectGeometry, object_geometry
from core.factory.metrics.hands import both_hands_on
from core.factory.metrics.penetration import penetration_depth
from core.factory.metrics.penetration_sum import paper_penetration, penetration_per_frame
from core.factory.metrics.proximity import contact_iou, contact_vertices, distance_to_object
from core.factory.metrics.upright import tipped_frames
from core.motion.motion import Motion

REACH_THRESHOLD_M = 0.02  # "<= 2 cm": D2O and penetration both use it
SKELETON_THRESHOLD_M = 0.25  # "% skeleton distance <= 25 cm" (on the paper's sum over joints)


@dataclass(frozen=True)
class MotionMetrics:
    """One motion's metrics.

    foot_skate: cm per frame at 30 fps (``core.factory.metrics.foot_skate``).
    d2o_m: body-to-object distance in the last frame, metres (0 when touching).
    penetration_m: OURS, not the paper's: the deepest object point inside the body
        during the first ``approach_frames`` frames, metres.
    skeleton_distance_m: mean per-joint distance of the last pose to the nearest anchor,
        object frame, metres (ours); NaN without anchors. nearest_anchor: its index (-1).
    contact_iou: IoU of the body vertices in contact for the last pose and for the
        nearest anchor's pose; NaN without anchors or when neither touches.
    tipped_frames: frames where torso and legs both lean over 60 degrees from the vertical
        (``core.factory.metrics.upright``; real motion: none).
    penetration_sum_m: THE PAPER'S penetration: per frame the sum over the 2,000 object
        points of their depth inside the body, averaged over the first ``approach_frames``
        frames (``core.factory.metrics.penetration_sum``), metres.
    skeleton_distance_sum_m: the paper's skeleton distance, the SUM over the 22 joints of
        the distance to the same nearest anchor, metres; NaN without anchors.
    penetration_sums: with ``penetration_profile=True``, the per-frame sums of every
        frame (metres; for the penetration-against-N_A curves), else empty.
    both_hands: a lift's last frame has both wrists within 5 cm of the object, on
        opposite sides or on a handle (``core.factory.metrics.hands``); None for a sit.
    sole_skate: OURS, beside the paper's: the same formula weighted by the right sole's
        height instead of the toe joint's (``sole_foot_skating``), cm per frame at 30 fps.
    """

    action: str
    num_frames: int
    foot_skate: float
    d2o_m: float
    penetration_m: float
    approach_frames: int
    exact_penetration_frames: int
    skeleton_distance_m: float
    nearest_anchor: int
    contact_iou: float
    tipped_frames: int = 0
    penetration_sum_m: float = float("nan")
    skeleton_distance_sum_m: float = float("nan")
    penetration_sums: tuple = ()
    both_hands: bool | None = None   # lift: both wrists on the object (``hands.py``); None for a sit
    sole_skate: float = float("nan")

    @property
    def reaches_object(self) -> bool:
        return self.d2o_m <= REACH_THRESHOLD_M

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class MetricsSummary:
    """The paper's table row over a set of motions.

    foot_skate: mean (cm per frame at 30 fps). pct_d2o_within_2cm: % of motions with
    D2O <= 2 cm; d2o_p95_m: 95th percentile of D2O (metres). skeleton_distance_m and
    contact_iou: means over motions that have them (NaN if none).
    pct_penetration_within_2cm: OURS: % of the motions that reach the object (D2O <= 2
    cm) whose deepest approach point is <= 2 cm (NaN if none reaches it); num_reaching:
    how many reach it. pct_tipped: % of motions with a tipped-over frame (``core.factory.metrics.upright``).
    skeleton_distance_sum_m: the paper's skeleton distance (sum over joints), mean over
    motions; pct_skeleton_within_25cm: % of the motions with anchors whose paper skeleton
    distance is <= 25 cm. pct_penetration_sum_within_2cm: THE PAPER'S: % of the reaching
    motions whose summed penetration averaged over N_A (``penetration_sum_m``) is <= 2 cm;
    penetration_sum_m: its mean over the reaching motions.
    """

    num_motions: int
    foot_skate: float
    pct_d2o_within_2cm: float
    d2o_p95_m: float
    skeleton_distance_m: float
    contact_iou: float
    pct_penetration_within_2cm: float
    num_reaching: int
    pct_tipped: float
    skeleton_distance_sum_m: float = float("nan")
    pct_skeleton_within_25cm: float = float("nan")
    pct_penetration_sum_within_2cm: float = float("nan")
    penetration_sum_m: float = float("nan")
    pct_both_hands: float = float("nan")   # lift: % of motions with both hands on the object
    sole_skate: float = float("nan")       # ours: the formula on the right sole's height (mean)

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


def _nanmean(values) -> float:
    values = np.asarray([v for v in values if not math.isnan(v)], dtype=np.float64)
    return float(values.mean()) if values.size else float("nan")


def summarize(metrics: list[MotionMetrics]) -> MetricsSummary:
    """Aggregate per-motion metrics into the paper's columns."""
    if not metrics:
        raise InputError("no motions to summarize")
    d2o = np.array([m.d2o_m for m in metrics])
    reaching = [m for m in metrics if m.reaches_object]
    pen_ok = [m.penetration_m <= REACH_THRESHOLD_M for m in reaching]
    pen_sum = [m.penetration_sum_m for m in reaching if not math.isnan(m.penetration_sum_m)]
    skel_sum = [m.skeleton_distance_sum_m for m in metrics if not math.isnan(m.skeleton_distance_sum_m)]
    # (None for a sit; the evaluation's tables carry missing values as NaN)
    hands = [bool(m.both_hands) for m in metrics
             if m.both_hands is not None and not (isinstance(m.both_hands, float) and math.isnan(m.both_hands))]
    return MetricsSummary(
        num_motions=len(metrics),
        foot_skate=float(np.mean([m.foot_skate for m in metrics])),
        pct_d2o_within_2cm=float(100.0 * np.mean(d2o <= REACH_THRESHOLD_M)),
        d2o_p95_m=float(np.percentile(d2o, 95)),
        skeleton_distance_m=_nanmean(m.skeleton_distance_m for m in metrics),
        contact_iou=_nanmean(m.contact_iou for m in metrics),
        pct_penetration_within_2cm=float(100.0 * np.mean(pen_ok)) if reaching else float("nan"),
        num_reaching=len(reaching),
        pct_tipped=float(100.0 * np.mean([m.tipped_frames > 0 for m in metrics])),
        skeleton_distance_sum_m=float(np.mean(skel_sum)) if skel_sum else float("nan"),
        pct_skeleton_within_25cm=float(100.0 * np.mean(np.array(skel_sum) <= SKELETON_THRESHOLD_M)) if skel_sum
        else float("nan"),
        pct_penetration_sum_within_2cm=float(100.0 * np.mean(np.array(pen_sum) <= REACH_THRESHOLD_M)) if pen_sum
        else float("nan"),
        penetration_sum_m=float(np.mean(pen_sum)) if pen_sum else float("nan"),
        pct_both_hands=float(100.0 * np.mean(hands)) if hands else float("nan"),
        sole_skate=_nanmean(m.sole_skate for m in metrics),
    )


@functools.lru_cache(maxsize=64)
def _capsules_for(body: BodyShape) -> BodyCapsules:
    # Three tapered capsules per bone: a tighter outline prunes more exact queries.
    return fit_capsules(body.vertices, body.weights, body.rest_joints, segments=3)


def _right_sole_heights(rotations: np.ndarray, translation: np.ndarray, skeleton) -> np.ndarray:
    """(F,) the right foot's lowest sole point per frame (the default body's plantar
    vertices, as the feet's finishing pass finds them)."""
    from core.generate.feet import sole_heights, sole_points

    return sole_heights(rotations, translation, sole_points(skeleton))[:, 1]


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def compute_metrics(
    motion: Motion,
    vertices=None,
    faces=None,
    action: str = "sit",
    anchors: AnchorSet | None = None,
    *,
    obj: ObjectGeometry | None = None,
    object_to_world: np.ndarray | None = None,
    body_shape: str | int = DEFAULT_SHAPE,
    approach: int | None = None,
    contact_tolerance: float = 0.0,
    penetration_method: str = "winding",
    seed: int = 0,
    paper_penetration_method: str = "pseudonormal",
    penetration_profile: bool = False,
) -> MotionMetrics:
    """Every metric of one motion against one object.

    Args:
        motion: the motion, world frame (30 fps expected; other rates are scored as is,
            foot skating per 1/30 s).
        vertices, faces: the object mesh, (V, 3) and (T, 3), in the same world frame.
            Or pass ``obj`` (from :func:`object_geometry`) to reuse an indexed mesh.
        action: "sit" or "lift" (sets N_A, see ``core.factory.metrics.approach``).
        anchors: anchor poses in the object's canonical frame; None skips the skeleton
            distance and contact IoU.
        object_to_world: (4, 4) the object's canonical frame in the world (default:
            identity, i.e. the world is the object's frame).
        body_shape: which template shape to fit to the motion's skeleton.
        approach: N_A override (frames).
        contact_tolerance: a vertex "in contact" is inside the object or this close to it.
        penetration_method: "winding" (exact, default) or "pseudonormal" (faster; see
            ``core.factory.metrics.penetration``).
        seed: the object surface samples' seed.
        paper_penetration_method: the query of the paper's summed penetration
            (``core.factory.metrics.penetration_sum``).
        penetration_profile: also keep the per-frame summed depths of every frame (not
            only the approach's) in ``penetration_sums``.
    """
    action = check_action(action)
    if obj is None:
        if vertices is None or faces is None:
            raise InputError("compute_metrics needs the object mesh (vertices, faces) or obj")
        obj = object_geometry(vertices, faces, seed=seed)
    to_world = np.eye(4) if object_to_world is None else np.asarray(object_to_world, dtype=np.float64)
    rotations = motion.rotation_matrices()
    translation = motion.root_translation
    joints = motion.joints()
    body = load_body_shape(body_shape, motion.skeleton)

    last_vertices, _ = skin(*body.tensors, rotations[-1], translation[-1])
    last_vertices = last_vertices.numpy()
    d2o = distance_to_object(last_vertices, obj)

    n_a = approach_frames(action, motion.num_frames, motion.fps) if approach is None else int(approach)
    n_a = min(max(n_a, 0), motion.num_frames)
    depth, exact_frames = penetration_depth(
        body, _capsules_for(body), rotations[:n_a], translation[:n_a], joints[:n_a], obj.points,
        method=penetration_method, points_tree=obj.points_tree,
    )
    n_sum = motion.num_frames if penetration_profile else n_a
    sums, _ = penetration_per_frame(
        body, _capsules_for(body), rotations[:n_sum], translation[:n_sum], joints[:n_sum], obj.points,
        method=paper_penetration_method, points_tree=obj.points_tree,
    )

    skel_dist, skel_sum, nearest, iou = float("nan"), float("nan"), -1, float("nan")
    if anchors is not None and len(anchors):
        world_to_object = np.linalg.inv(to_world)
        skel_dist, skel_sum, nearest = skeleton_distances(_transform(joints[-1], world_to_object), anchors)
        a_rot, a_root, a_skeleton = anchors.pose(nearest)
        anchor_body = load_body_shape(body_shape, a_skeleton)
        anchor_vertices, _ = skin(*anchor_body.tensors, a_rot, a_root)
        anchor_vertices = _transform(anchor_vertices.numpy(), to_world)
        iou = contact_iou(
            contact_vertices(last_vertices, obj, contact_tolerance),
            contact_vertices(anchor_vertices, obj, contact_tolerance),
        )

    return MotionMetrics(
        action=action,
        num_frames=motion.num_frames,
        foot_skate=foot_skating(joints, motion.fps),
        d2o_m=d2o,
        penetration_m=depth,
        approach_frames=n_a,
        exact_penetration_frames=exact_frames,
        skeleton_distance_m=skel_dist,
        nearest_anchor=nearest,
        contact_iou=iou,
        tipped_frames=tipped_frames(joints),
        penetration_sum_m=paper_penetration(sums, n_a),
        skeleton_distance_sum_m=skel_sum,
        penetration_sums=tuple(float(x) for x in sums) if penetration_profile else (),
        both_hands=both_hands_on(joints[-1], obj) if action == "lift" else None,
        sole_skate=sole_foot_skating(joints, _right_sole_heights(rotations, translation, motion.skeleton), motion.fps),
    )


def evaluate_motions(motions: list[Motion], vertices, faces, action: str, anchors: AnchorSet | None = None, **kwargs) -> list[MotionMetrics]:
    """:func:`compute_metrics` for many motions against one object (indexed once)."""
    obj = kwargs.pop("obj", None) or object_geometry(vertices, faces, seed=kwargs.get("seed", 0))
    return [compute_metrics(m, action=action, anchors=anchors, obj=obj, **kwargs) for m in motions]


__all__ = ["MotionMetrics", "MetricsSummary", "compute_metrics", "evaluate_motions", "summarize"]

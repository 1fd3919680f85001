"""Build ``core/body/assets/body_template.npz`` from the Anny body model. Run once, by hand.

Anny (Apache-2.0 code, CC0 MakeHuman assets) is NOT a dependency of the project: it
needs warp-lang and builds a ~800 MB cache on first use (about 2-3 minutes). Install it
in a separate virtualenv and run this script with that interpreter, from the
repository root:

    python3 -m venv /work/anny-venv
    /work/anny-venv/bin/pip install torch==2.13.0 anny==0.6.2 fast-simplification==0.2.0 \
        trimesh==5.2.5 numpy==1.26.4 scipy==1.17.1 rtree==1.4.1 matplotlib
    /work/anny-venv/bin/python tools/build_body_template.py            # the asset
    /work/anny-venv/bin/python tools/build_body_template.py --figures  # docs/body_*.png

(torch is pinned: a plain ``torch`` pulls a multi-GB CUDA build.) The script imports
``core.skeleton`` and ``core.body.skinning`` from this repository (numpy and torch only).

What it does, per body shape (``SHAPES``: Anny phenotypes of 30-year-olds, the height
and weight values taken from Anny's own WHO-calibrated shape distribution: its mean,
5th and 95th percentiles):

1. Anny's rest mesh on its ``notoes`` topology (Anny's own retopology of the MakeHuman
   body without separate toes: 12,272 vertices, closed and manifold), its bone heads and
   skinning weights (104-bone "anny" rig).
2. Axes: Anny is Z up facing -Y with the person's left at +X; we turn it half a turn
   about Z (x, y) -> (-x, -y) to face +Y with the left at -X.
3. Joints: our 22 joints are placed at Anny bone heads (``JOINT_FROM_ANNY``); spine3,
   which Anny lacks, halfway between spine01's head and neck01's head (as the CMU
   loader interpolates it between chest and neck); the collars at the head of Anny's
   shoulder01 (10 cm out from the midline, where CMU's collar joints are, rather than at
   the clavicle's head beside the sternum); the toe joints ("left_foot") at the mean of
   the five toe-base heads (the ball of the foot). Left and right are symmetrised.
4. Weights: each Anny bone's weight goes to the one joint of ours whose rotation moves
   it (``joint_for_anny_bone``); Anny's spine01 spans our spine2 and spine3 and is split
   between them by height (a smoothstep across the middle of the bone).
5. Rest pose: Anny's rest is an A-pose (upper arms ~48 degrees below horizontal,
   elbows bent forward). We re-pose it to OUR T-pose with the folded weights: the
   shoulders turn the upper arms onto the horizontal +-X axis and the elbows straighten
   the forearms onto the same axis (legs, spine and head stay as Anny has them).
   Storing the T-pose keeps one contract for every user: posing with identity
   rotations gives the template back. The soles are put on z = 0, the pelvis above the
   origin.
6. Decimation (once, on the reference shape): fast-simplification (quadric edge
   collapse) to ``TARGET_FACES`` triangles; every decimated vertex is then tied to its
   closest point on the full mesh (triangle + barycentric coordinates), and each shape's
   decimated vertices and the shared weights are read off its own full mesh at those
   points. All shapes share one watertight topology.

The output is checked (watertight, consistently wound, outward volume, weights summing
to 1) and written compressed.

``--figures`` skips the build and draws ``docs/body_shapes.png`` (every shape at rest)
and ``docs/body_sitting.png`` (the template posed sitting on a library chair) from the
shipped asset, with matplotlib (installed in the Anny virtualenv, not the project's).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from core.skeleton import JOINT_INDEX, JOINT_NAMES, MIRROR_INDEX, NUM_JOINTS  # noqa: E402

OUTPUT = REPO / "core" / "body" / "assets" / "body_template.npz"
TARGET_FACES = 10_000
ANNY_TOPOLOGY = "notoes"
REFERENCE_SHAPE = "average_male"
# Anny "age" of a 30-year-old (SimpleShapeDistribution.morphological_age_mapping).
ADULT_AGE = 0.7857


@dataclass(frozen=True)
class ShapeSpec:
    name: str
    phenotype: dict


# Height/weight/muscle values: Anny's WHO-calibrated distributions for a 30-year-old
# (SimpleShapeDistribution: boys / girls conditional Beta distributions), mean, p5, p95.
_MALE = dict(gender=0.0, age=ADULT_AGE, height=0.391, weight=0.382, muscle=0.389, proportions=0.5)
_FEMALE = dict(gender=1.0, age=ADULT_AGE, height=0.347, weight=0.640, muscle=0.338, proportions=0.5)
SHAPES = (
    ShapeSpec("average_male", _MALE),
    ShapeSpec("average_female", _FEMALE),
    ShapeSpec("tall_male", {**_MALE, "height": 0.515}),
    ShapeSpec("short_female", {**_FEMALE, "height": 0.228}),
    ShapeSpec("slim_male", {**_MALE, "weight": 0.007}),
    ShapeSpec("heavy_male", {**_MALE, "weight": 0.925}),
    ShapeSpec("slim_female", {**_FEMALE, "weight": 0.104}),
    ShapeSpec("heavy_female", {**_FEMALE, "weight": 0.992}),
)

# Our joint -> the Anny bone whose head is its position (sides by suffix .L/.R).
JOINT_FROM_ANNY = {
    "pelvis": "root",
    "spine1": "spine02",
    "spine2": "spine01",
    "neck": "neck01",
    "head": "head",
    "hip": "upperleg01",
    "knee": "lowerleg01",
    "ankle": "foot",
    "collar": "shoulder01",
    "shoulder": "upperarm01",
    "elbow": "lowerarm01",
    "wrist": "wrist",
}


def joint_for_anny_bone(label: str) -> str:
    """Which of our joints moves Anny bone ``label`` (its weight is folded onto it)."""
    side = ""
    base = label
    if label.endswith(".L") or label.endswith(".R"):
        side = "left_" if label.endswith(".L") else "right_"
        base = label[:-2]
    if base in ("root", "pelvis", "spine05", "spine04", "spine03"):
        return "pelvis"
    if base == "spine02":
        return "spine1"
    if base == "spine01":
        return "spine2"  # split with spine3 by height, see fold_weights
    if base.startswith("neck"):
        return "neck"
    if base in ("head", "eye", "jaw") or base.startswith("tongue"):
        return "head"
    if base.startswith("upperleg"):
        return side + "hip"
    if base.startswith("lowerleg"):
        return side + "knee"
    if base == "foot":
        return side + "ankle"
    if base.startswith("toe"):
        return side + "foot"
    if base == "clavicle":
        return "spine3"  # the clavicle runs from the sternum to our collar joint
    if base == "shoulder01":
        return side + "collar"
    if base.startswith("upperarm"):
        return side + "shoulder"
    if base.startswith("lowerarm"):
        return side + "elbow"
    if base == "wrist" or base.startswith("finger") or base.startswith("metacarpal"):
        return side + "wrist"
    raise ValueError(f"no joint of ours for Anny bone {label!r}")


# --- Anny ---------------------------------------------------------------------------------


def build_anny():
    import anny
    import torch

    return anny.Anny(topology=ANNY_TOPOLOGY).to(dtype=torch.float64)


def anny_rest(model, phenotype: dict):
    """(vertices (N, 3), bone heads (B, 3)) of one phenotype at Anny's rest, Anny axes."""
    import torch

    with torch.no_grad():
        p = model._parse_parameter_kwargs(phenotype, model.phenotype_labels, 0.5, "phenotype_kwargs")
        lc = model._parse_parameter_kwargs(None, model.local_change_labels, 0.0, "local_changes_kwargs")
        fa = model._parse_parameter_kwargs(None, model.facial_action_labels, 0.0, "facial_actions")
        coeffs = model._get_phenotype_blendshape_coefficients(p, lc, fa)
        rest = model.get_rest_model(coeffs)
    return rest["rest_vertices"][0].numpy(), rest["rest_bone_heads"][0].numpy()


def to_our_axes(x: np.ndarray) -> np.ndarray:
    """Anny (facing -Y, left +X) -> ours (facing +Y, left -X): half a turn about Z."""
    return x * np.array([-1.0, -1.0, 1.0])


# --- joints and weights -------------------------------------------------------------------


def our_joints(heads: np.ndarray, labels: list[str]) -> np.ndarray:
    """(B, 3) Anny bone heads (our axes) -> (22, 3) our joints, left/right symmetrised."""
    at = {label: heads[i] for i, label in enumerate(labels)}
    joints = np.zeros((NUM_JOINTS, 3))
    for j, name in enumerate(JOINT_NAMES):
        if name == "spine3":
            joints[j] = 0.5 * (at["spine01"] + at["neck01"])
        elif name.endswith("_foot"):
            suffix = ".L" if name.startswith("left_") else ".R"
            joints[j] = np.mean([at[f"toe{k}-1{suffix}"] for k in range(1, 6)], axis=0)
        elif name.startswith(("left_", "right_")):
            suffix = ".L" if name.startswith("left_") else ".R"
            joints[j] = at[JOINT_FROM_ANNY[name.split("_", 1)[1]] + suffix]
        else:
            joints[j] = at[JOINT_FROM_ANNY[name]]
    mirrored = joints[list(MIRROR_INDEX)] * np.array([-1.0, 1.0, 1.0])
    return 0.5 * (joints + mirrored)


def fold_weights(model, vertices: np.ndarray, heads: np.ndarray) -> np.ndarray:
    """Anny's sparse (N, K) weights over 104 bones -> dense (N, 22) over our joints."""
    labels = list(model.bone_labels)
    w = model.vertex_bone_weights.numpy()
    idx = model.vertex_bone_indices.numpy()
    target = np.array([JOINT_INDEX[joint_for_anny_bone(label)] for label in labels])
    dense = np.zeros((w.shape[0], NUM_JOINTS))
    np.add.at(dense, (np.repeat(np.arange(w.shape[0]), w.shape[1]), target[idx].ravel()), w.ravel())
    # Split Anny's spine01 between our spine2 (below its middle) and spine3 (above).
    s01, n01 = heads[labels.index("spine01")], heads[labels.index("neck01")]
    t = ((vertices - s01) @ (n01 - s01)) / float((n01 - s01) @ (n01 - s01))
    u = np.clip((t - 0.3) / 0.4, 0.0, 1.0)
    up = u * u * (3 - 2 * u)
    spine01_weight = np.zeros(w.shape[0])
    np.add.at(spine01_weight, np.repeat(np.arange(w.shape[0]), w.shape[1]), np.where(idx == labels.index("spine01"), w, 0.0).ravel())
    dense[:, JOINT_INDEX["spine2"]] -= spine01_weight * up
    dense[:, JOINT_INDEX["spine3"]] += spine01_weight * up
    dense = np.clip(dense, 0.0, None)
    return dense / dense.sum(axis=1, keepdims=True)


# --- re-posing A -> T ---------------------------------------------------------------------


def rotation_between(a, b):
    from core.body.adapt import rotation_between as rb

    return rb(np.asarray(a, float), np.asarray(b, float))


def t_pose_rotations(joints: np.ndarray) -> np.ndarray:
    """(22, 3, 3) local rotations taking the A-pose joints to our T-pose: upper arms and
    forearms onto the horizontal axis pointing away from the body (-X left, +X right)."""
    local = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    for side, sign in (("left_", -1.0), ("right_", 1.0)):
        s, e, w = (JOINT_INDEX[side + n] for n in ("shoulder", "elbow", "wrist"))
        target = np.array([sign, 0.0, 0.0])
        r_shoulder = rotation_between(joints[e] - joints[s], target)
        r_elbow_world = rotation_between(r_shoulder @ (joints[w] - joints[e]), target) @ r_shoulder
        local[s] = r_shoulder  # the collar above it is not rotated: its world rotation is I
        local[e] = r_shoulder.T @ r_elbow_world
    return local


def repose(vertices, weights, joints, local):
    """Skin (N, 3) vertices and (22, 3) joints with local rotations (22, 3, 3)."""
    import torch

    from core.body.skinning import skin

    v, j = skin(vertices, weights, joints, torch.from_numpy(local), torch.from_numpy(joints[0].copy()))
    return v.numpy(), j.numpy()


# --- decimation ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Decimation:
    faces: np.ndarray        # (T, 3) decimated faces
    triangles: np.ndarray    # (V,) full-mesh triangle under each decimated vertex
    barycentric: np.ndarray  # (V, 3)

    def apply(self, full_faces: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Read per-vertex ``values`` (N, ...) of the full mesh at the decimated vertices."""
        corners = full_faces[self.triangles]  # (V, 3)
        return np.einsum("vc,vc...->v...", self.barycentric, values[corners])


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int) -> Decimation:
    import fast_simplification
    import trimesh

    points, tris = fast_simplification.simplify(vertices, faces.astype(np.int32), target_count=target_faces, agg=3)
    full = trimesh.Trimesh(vertices, faces, process=False)
    closest, _, triangle = trimesh.proximity.closest_point(full, points)
    bary = trimesh.triangles.points_to_barycentric(full.triangles[triangle], closest)
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=1, keepdims=True)
    return Decimation(np.asarray(tris, dtype=np.int64), np.asarray(triangle, dtype=np.int64), bary)


# --- checks -------------------------------------------------------------------------------


def check_mesh(vertices: np.ndarray, faces: np.ndarray, name: str) -> dict:
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    info = dict(
        watertight=bool(mesh.is_watertight),
        winding_consistent=bool(mesh.is_winding_consistent),
        volume=float(mesh.volume),
        height=float(np.ptp(vertices[:, 2])),
        pieces=len(mesh.split(only_watertight=False)),
    )
    if not (info["watertight"] and info["winding_consistent"] and info["volume"] > 0 and info["pieces"] == 1):
        raise SystemExit(f"shape {name}: the decimated mesh is not one closed outward surface: {info}")
    return info


# --- figures ------------------------------------------------------------------------------


def _draw(ax, meshes, azimuth_deg: float, elevation_deg: float = 12.0):
    """Painter's-algorithm render of [(vertices, faces, rgb)] on a matplotlib axis;
    orthographic camera on a circle around Z: azimuth 0 stands at +Y and looks at the
    body's front, 90 at +X (the person's right side)."""
    from matplotlib.collections import PolyCollection

    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    back = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])  # towards the camera
    right = np.array([np.cos(az), -np.sin(az), 0.0])
    up = np.cross(right, back)
    light = back + np.array([0.4, 0.2, 0.8])
    light /= np.linalg.norm(light)
    polys, colours, depths = [], [], []
    for vertices, faces, rgb in meshes:
        tri = vertices[faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        # Smooth shading: average the face normals at each vertex, then over each face.
        vn = np.zeros_like(vertices)
        np.add.at(vn, faces.ravel(), np.repeat(normal, 3, axis=0))
        vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)
        shade_n = vn[faces].mean(axis=1)
        keep = normal @ back > 0
        shade = 0.3 + 0.7 * np.clip(shade_n[keep] @ light, 0.0, 1.0)
        polys.append(np.stack([tri[keep] @ right, tri[keep] @ up], axis=-1))
        colours.append(np.clip(np.asarray(rgb)[None] * shade[:, None], 0, 1))
        depths.append(tri[keep].mean(axis=1) @ back)
    order = np.argsort(np.concatenate(depths))
    polys, colours = np.concatenate(polys)[order], np.concatenate(colours)[order]
    ax.add_collection(PolyCollection(polys, facecolors=colours, edgecolors=colours, linewidths=0.2))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.axis("off")


SKIN = (0.85, 0.70, 0.58)
WOOD = (0.62, 0.45, 0.30)


def sitting_pose(body):
    """Hips and knees bent 90 degrees, arms lowered; root placed on a library chair."""
    from core.body import posed_body
    from core.objects.library import make_object
    from core.rotations import matrix_from_axis_angle

    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    for side, sign in (("left", -1.0), ("right", 1.0)):
        rot[JOINT_INDEX[f"{side}_hip"]] = matrix_from_axis_angle(np.array([np.pi / 2, 0.0, 0.0]))
        rot[JOINT_INDEX[f"{side}_knee"]] = matrix_from_axis_angle(np.array([-np.pi / 2, 0.0, 0.0]))
        shoulder = matrix_from_axis_angle(np.array([0.0, sign * 1.35, 0.0]))  # arm down the side
        rot[JOINT_INDEX[f"{side}_shoulder"]] = shoulder
        # Forearm forward onto the thigh: a world turn about X, written in the arm's frame.
        rot[JOINT_INDEX[f"{side}_elbow"]] = shoulder.T @ matrix_from_axis_angle(np.array([1.1, 0.0, 0.0])) @ shoulder
    chair = make_object("chair", seed=0)
    vertices, _ = posed_body(body, rot, np.zeros(3))
    v = vertices.numpy()
    # Buttocks on the seat: the lowest vertex of the pelvis and thighs at seat height,
    # the hips above the seat's middle.
    seat_part = np.isin(body.weights.argmax(axis=1), [JOINT_INDEX[n] for n in ("pelvis", "left_hip", "right_hip")])
    hips = 0.5 * (body.rest_joints[JOINT_INDEX["left_hip"]] + body.rest_joints[JOINT_INDEX["right_hip"]]) - body.rest_joints[0]
    shift = np.array([chair.seat.centre[0], chair.seat.centre[1] - 0.06 - hips[1], chair.seat.height - v[seat_part, 2].min()])
    return v + shift, chair


def draw_figures() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from core.body import load_body_template

    template = load_body_template()
    docs = REPO / "docs"
    n = template.num_shapes
    fig, axes = plt.subplots(2, n, figsize=(1.9 * n, 6.4), gridspec_kw={"height_ratios": [1.0, 1.0]})
    for i in range(n):
        shape = template.shape(i)
        _draw(axes[0, i], [(shape.vertices, shape.faces, SKIN)], azimuth_deg=0.0, elevation_deg=0.0)
        axes[0, i].set_xlim(-0.98, 0.98)
        axes[0, i].set_ylim(-0.02, 2.0)
        axes[0, i].set_title(f"{shape.name}\n{np.ptp(shape.vertices[:, 2]):.2f} m", fontsize=9)
        _draw(axes[1, i], [(shape.vertices, shape.faces, SKIN)], azimuth_deg=90.0, elevation_deg=0.0)
        axes[1, i].set_xlim(-0.5, 0.5)
        axes[1, i].set_ylim(-0.02, 2.0)
    fig.suptitle("core/body template shapes (made from Anny): rest T-pose, front and side", fontsize=11)
    fig.tight_layout()
    fig.savefig(docs / "body_shapes.png", dpi=110)
    plt.close(fig)

    body = template.shape("average_male")
    vertices, chair = sitting_pose(body)
    fig, axes = plt.subplots(1, 2, figsize=(9, 5.4))
    for ax, azimuth, title in ((axes[0], 35.0, "three-quarter view"), (axes[1], 90.0, "side view")):
        _draw(ax, [(vertices, body.faces, SKIN), (chair.vertices, chair.faces, WOOD)], azimuth_deg=azimuth)
        ax.set_title(title, fontsize=10)
    fig.suptitle("average_male sitting on make_object('chair', seed=0): hips and knees at 90 degrees", fontsize=11)
    fig.tight_layout()
    fig.savefig(docs / "body_sitting.png", dpi=110)
    plt.close(fig)
    print(f"wrote {docs / 'body_shapes.png'} and {docs / 'body_sitting.png'}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--output", type=Path, default=OUTPUT)
    parser.add_argument("--target-faces", type=int, default=TARGET_FACES)
    parser.add_argument("--figures", action="store_true", help="only draw docs/body_*.png from the shipped asset")
    args = parser.parse_args(argv)
    if args.figures:
        draw_figures()
        return 0

    import anny

    t0 = time.time()
    model = build_anny()
    labels = list(model.bone_labels)
    full_faces = model.faces.numpy().astype(np.int64)
    print(f"Anny {anny.__version__} ({ANNY_TOPOLOGY}): {model.template_vertices.shape[0]} vertices, "
          f"{full_faces.shape[0]} faces, {len(labels)} bones; built in {time.time() - t0:.0f} s")

    reference_index = [s.name for s in SHAPES].index(REFERENCE_SHAPE)
    rest = [anny_rest(model, s.phenotype) for s in SHAPES]
    rest = [(to_our_axes(v), to_our_axes(h)) for v, h in rest]
    ref_v, ref_h = rest[reference_index]
    weights_full = fold_weights(model, ref_v, ref_h)  # shape-independent (Anny's are)

    posed_full, posed_joints = [], []
    for (v, h), spec in zip(rest, SHAPES):
        joints = our_joints(h, labels)
        v_t, j_t = repose(v, weights_full, joints, t_pose_rotations(joints))
        # Soles on z = 0, pelvis above the origin.
        shift = np.array([-j_t[0, 0], -j_t[0, 1], -v_t[:, 2].min()])
        posed_full.append(v_t + shift)
        posed_joints.append(j_t + shift)

    dec = decimate(posed_full[reference_index], full_faces, args.target_faces)
    vertices = np.stack([dec.apply(full_faces, v) for v in posed_full])
    weights = dec.apply(full_faces, weights_full)
    weights[weights < 1e-4] = 0.0  # tiny weights cost file size and nothing else
    weights /= weights.sum(axis=1, keepdims=True)
    joints = np.stack(posed_joints)
    # Re-seat each decimated shape on the floor (decimation moves the soles by < 1 mm).
    lift = -vertices[:, :, 2].min(axis=1)
    vertices[:, :, 2] += lift[:, None]
    joints[:, :, 2] += lift[:, None]

    for spec, v in zip(SHAPES, vertices):
        info = check_mesh(v, dec.faces, spec.name)
        print(f"  {spec.name:15s} height {info['height']:.3f} m  volume {info['volume'] * 1000:.1f} L  "
              f"{v.shape[0]} vertices {dec.faces.shape[0]} faces")

    phenotype_labels = list(model.phenotype_labels)
    phenotypes = np.array([[s.phenotype.get(k, 0.5) for k in phenotype_labels] for s in SHAPES])
    source = (f"anny {anny.__version__}, topology {ANNY_TOPOLOGY}, rig anny ({len(labels)} bones) folded onto 22 joints; "
              f"A-pose re-posed to T-pose by LBS; fast-simplification to {dec.faces.shape[0]} faces; "
              f"built by tools/build_body_template.py")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp,
        vertices=vertices.astype(np.float32),
        faces=dec.faces.astype(np.int32),
        weights=weights.astype(np.float32),
        rest_joints=joints,
        shape_names=np.array([s.name for s in SHAPES]),
        phenotypes=phenotypes,
        phenotype_labels=np.array(phenotype_labels),
        joint_names=np.array(JOINT_NAMES),
        source=np.array(source),
    )
    os.replace(tmp, args.output)
    print(f"wrote {args.output} ({args.output.stat().st_size / 1e6:.2f} MB) in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

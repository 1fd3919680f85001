"""The object's front read from its geometry (``core.objects.front``): library objects
turned to eight directions with three starts each, and a generalisation set of seats
built here whose proportions the library does not draw (a sofa, a tall-backed chair, a
bar stool with a back, a garden bench with a back, a deep square armchair)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.factory.data.standin import Box, box_mesh
from core.generate import GenerationRequest, load_models, prepare_scene
from core.objects.front import ELONGATED, estimate_front, footprint_axes, object_frame_from_front
from core.objects.library import make_object


def turn(yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def legs(w, d, h, t=0.04):
    return [Box((sx * (w / 2 - t / 2), sy * (d / 2 - t / 2), h / 2), (t, t, h)) for sx in (-1, 1) for sy in (-1, 1)]


# canonical frame: front +Y, the back (where there is one) at -Y
GENERALISATION = {
    "sofa": [Box((0, 0, 0.21), (1.9, 0.85, 0.42)), Box((0, -0.33, 0.65), (1.9, 0.2, 0.46)),
             Box((-0.85, 0.05, 0.52), (0.2, 0.75, 0.2)), Box((0.85, 0.05, 0.52), (0.2, 0.75, 0.2))],
    "tall_back_chair": legs(0.5, 0.5, 0.45) + [Box((0, 0, 0.46), (0.5, 0.5, 0.03)),
                                                 Box((0, -0.23, 0.95), (0.5, 0.04, 0.95))],
    "bar_stool_with_back": legs(0.4, 0.4, 0.76, 0.03) + [Box((0, 0, 0.77), (0.4, 0.4, 0.03)),
                                                         Box((0, -0.19, 1.0), (0.4, 0.03, 0.4))],
    "garden_bench_with_back": legs(1.5, 0.45, 0.43) + [Box((0, 0, 0.44), (1.5, 0.45, 0.03)),
                                                       Box((0, -0.21, 0.7), (1.5, 0.04, 0.45))],
    "deep_armchair": [Box((0, 0, 0.2), (0.95, 0.95, 0.4)), Box((0, -0.38, 0.62), (0.95, 0.2, 0.45)),
                      Box((-0.4, 0.05, 0.52), (0.15, 0.85, 0.25)), Box((0.4, 0.05, 0.52), (0.15, 0.85, 0.25))],
}


def fronts_found(vertices, faces, long_side_ok=False):
    """Share of 8 turns x 3 starts (up to 50 degrees off the front) whose estimate is the
    true front (within 10 degrees; either long side where ``long_side_ok``)."""
    right = []
    for d in range(8):
        r = turn(45 * d + 7)
        v = np.asarray(vertices, np.float64) @ r.T + [1.0, -2.0, 0.0]
        true = r[:2, :2] @ [0.0, 1.0]
        for off in (-50, 0, 40):
            start = np.array([1.0, -2.0]) + 2.5 * (turn(off)[:2, :2] @ true)
            got = estimate_front(v, faces, start).direction
            cos = abs(got @ true) if long_side_ok else got @ true
            right.append(cos > math.cos(math.radians(10)))
    return float(np.mean(right))


@pytest.mark.parametrize("kind", ["chair", "armchair"])
def test_a_backrest_decides_the_front_of_library_seats(kind):
    for seed in range(3):
        obj = make_object(kind, seed)
        assert fronts_found(obj.vertices, obj.faces) >= 0.95, (kind, seed)


@pytest.mark.parametrize("kind", ["bench", "table", "box", "suitcase"])
def test_elongated_objects_face_the_person_from_a_long_side(kind):
    """Elongated ones from a long side; near-square ones (a square table, a cube-like
    box) have no such side: from the side that faces the start."""
    for seed in range(4):
        obj = make_object(kind, seed)
        w, d = sorted(obj.size[:2])[::-1]
        if w / d > ELONGATED:
            assert fronts_found(obj.vertices, obj.faces, long_side_ok=True) >= 0.95, (kind, seed)
        else:
            for yaw in (0.0, 100.0, 250.0):
                v = np.asarray(obj.vertices) @ turn(yaw).T
                for bearing in range(0, 360, 30):
                    start = 2.5 * np.array([-math.sin(math.radians(bearing)), math.cos(math.radians(bearing))])
                    got = estimate_front(v, obj.faces, start).direction
                    assert got @ start / np.linalg.norm(start) >= math.cos(math.radians(45)) - 1e-6


@pytest.mark.parametrize("name", sorted(GENERALISATION))
def test_seats_the_library_does_not_draw(name):
    vertices, faces = box_mesh(GENERALISATION[name])
    vertices = vertices - [0.0, 0.0, vertices[:, 2].min()]
    assert fronts_found(vertices, faces) >= 0.95, name


def test_an_object_without_a_back_faces_the_start():
    obj = make_object("stool_low_square", 0)
    for start, want in (((0.0, 3.0), (0.0, 1.0)), ((-3.0, 0.2), (-1.0, 0.0))):
        est = estimate_front(obj.vertices, obj.faces, np.array(start))
        assert est.reason == "facing the person" and est.direction @ np.array(want) > 0.99


def test_footprint_axes_of_a_turned_rectangle():
    xy = np.array([[x, y] for x in (-1.0, 1.0) for y in (-0.25, 0.25)]) @ turn(30)[:2, :2].T
    axis, extent = footprint_axes(xy)
    assert min(abs(axis @ (turn(30)[:2, :2] @ [1, 0])), abs(axis @ (turn(30)[:2, :2] @ [0, 1]))) < 1e-6 or \
        abs(abs(axis @ (turn(30)[:2, :2] @ [1, 0])) - 1) < 1e-6
    np.testing.assert_allclose(sorted(extent), [0.5, 2.0], atol=1e-9)


def test_the_frame_from_the_front_is_the_canonical_frame_of_a_turned_chair():
    obj = make_object("chair", 1)
    r = turn(123.0)
    v = np.asarray(obj.vertices) @ r.T + [0.5, 0.7, 0.0]
    frame = object_frame_from_front(v, estimate_front(v, obj.faces))
    want = np.eye(4)
    want[:3, :3], want[:3, 3] = r, [0.5, 0.7, 0.0]
    np.testing.assert_allclose(frame, want, atol=2e-3)


def test_generate_auto_uses_the_estimated_frame():
    obj = make_object("armchair", 2)
    r = turn(200.0)
    v = np.asarray(obj.vertices) @ r.T
    scene = prepare_scene(GenerationRequest(action="sit", vertices=v, faces=obj.faces, num_samples=3, seed=0),
                          load_models("sit"))
    frame = scene.world_from_objects[0]
    assert len(set(scene.fronts)) == 1 and scene.fronts[0].startswith("yaw")
    np.testing.assert_allclose(frame[:3, :3], r, atol=2e-3)
    # the default start stands in front of the seat, facing it
    start = scene.world_from_person.matrix()[:2, 3]
    assert (start - frame[:2, 3]) @ (r[:2, :2] @ [0.0, 1.0]) > 1.5


def test_the_evaluations_front_is_scored_only_where_there_is_one():
    """``front_is_right``: a seat with a back has one front (+y in its canonical frame), an
    elongated object either long side, a stool or a near-square box none to score."""
    from core.objects.front import front_is_right

    chair = make_object("chair", 0)
    assert front_is_right("chair", chair.vertices, (0.0, 1.0)) is True
    assert front_is_right("chair", chair.vertices, (0.0, -1.0)) is False
    assert front_is_right("chair", chair.vertices, (1.0, 0.0)) is False
    long_box = np.array([[-0.8, -0.2, 0.0], [0.8, 0.2, 0.4]])
    assert front_is_right("bench", long_box, (0.0, -1.0)) is True
    assert front_is_right("bench", long_box, (1.0, 0.0)) is False
    cube = np.array([[-0.2, -0.2, 0.0], [0.2, 0.2, 0.4]])
    assert front_is_right("box", cube, (1.0, 0.0)) is None
    assert front_is_right("stool_low_round", make_object("stool_low_round", 0).vertices, (0.0, 1.0)) is None

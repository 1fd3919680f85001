"""Seats settle onto the body surface: the fitted object touches the seated body the
way the metrics measure it (body surface, not the capsule outline)."""

from __future__ import annotations

import numpy as np

from core.factory.anchors.fit import MAX_SEAT_SETTLE_M, settle_seat_on_body
from core.factory.anchors.objects import ObjectSpec

SEAT = ObjectSpec("stool", {"seat_height": 0.45, "seat_width": 0.5, "seat_depth": 0.4, "seat_thickness": 0.04, "leg": 0.04})


def test_the_seat_moves_to_the_lowest_body_point_over_it():
    pose = np.eye(4)
    over = np.array([[0.0, 0.0, 0.49], [0.1, 0.05, 0.51]])          # 4 cm above the seat top
    outside = np.array([[0.0, 0.6, 0.30], [0.9, 0.0, 0.1]])          # legs in front, elsewhere
    raised = settle_seat_on_body(SEAT, pose, np.concatenate([over, outside]))
    assert raised.params["seat_height"] == 0.49
    assert {k: v for k, v in raised.params.items() if k != "seat_height"} == \
        {k: v for k, v in SEAT.params.items() if k != "seat_height"}
    sunk = settle_seat_on_body(SEAT, pose, np.array([[0.0, 0.0, 0.42]]))
    assert sunk.params["seat_height"] == 0.42                          # the body no longer sinks in
    far = settle_seat_on_body(SEAT, pose, np.array([[0.0, 0.0, 0.45 + MAX_SEAT_SETTLE_M + 0.05]]))
    assert far.params == SEAT.params                                   # nothing near: left as fitted
    moved = np.eye(4)
    moved[:3, 3] = [2.0, 0.0, 0.0]                                     # object 2 m along +X in the person frame
    assert settle_seat_on_body(SEAT, moved, over + [2.0, 0.0, 0.0]).params["seat_height"] == 0.49
    box = ObjectSpec("box", {"width": 0.4, "depth": 0.3, "height": 0.3})
    assert settle_seat_on_body(box, pose, over) is box


def test_fitted_cmu_seats_touch_the_body_surface(cmu_dataset):
    from core.factory.anchors.anchor import anchors_from_list
    from core.factory.metrics.evaluate import compute_metrics
    from core.motion.motion import Motion
    from core.skeleton import Skeleton

    # all sit anchors: with the capsule fit alone 69% touch, settled onto the body 94%
    anchors = anchors_from_list(cmu_dataset, action="sit")
    d2o = []
    for a in anchors:
        v, f = a.object.mesh()
        m = compute_metrics(Motion.from_matrices(a.rotations[None], a.root[None], Skeleton(a.offsets)), v, f, "sit",
                            approach=1)
        d2o.append(m.d2o_m)
        assert m.penetration_m <= 0.05
    assert np.mean(np.array(d2o) <= 0.02) >= 0.85, d2o

"""Annotations of a frame's results: bones, joints, boxes and labels in the order and at the positions drawn."""

import numpy as np
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

from detta_studio.recording.annotations import add_boxes, add_skeletons
from detta_studio.types import SKELETON_EDGES, Skeleton


def _xy(points_annotation):
    return [(point.x, point.y) for point in points_annotation.points]


def test_skeleton_bones_join_visible_joints_only_skeleton_by_skeleton_in_edge_order():
    rng = np.random.default_rng(3)
    joints = rng.uniform(0, 640, (3, 8, 2))
    visible = np.ones((3, 8), bool)
    visible[0, 1] = False  # the neck: no head-neck bone, no shoulder bones
    visible[2, [5, 6, 7]] = False
    annotations = ImageAnnotations()
    add_skeletons(annotations, 5, Skeleton(np.arange(3), joints, np.ones((3, 8)), visible), (1.0, 0.0, 0.0))
    bones, points = annotations.points
    assert bones.type == PointsAnnotation.LINE_LIST and points.type == PointsAnnotation.POINTS
    expected_bones = [tuple(joints[n, end]) for n in range(3) for a, b in SKELETON_EDGES if visible[n, a] and visible[n, b]
                      for end in (a, b)]
    assert _xy(bones) == expected_bones and len(expected_bones) == 2 * (4 + 7 + 4)
    assert _xy(points) == [tuple(joints[n, j]) for n in range(3) for j in range(8) if visible[n, j]]
    annotations = ImageAnnotations()
    add_skeletons(annotations, 5, Skeleton(np.arange(1), joints[:1], np.ones((1, 8)), np.zeros((1, 8), bool)), (1.0, 0.0, 0.0))
    assert len(annotations.points) == 0  # nothing visible, nothing drawn


def test_boxes_are_closed_rectangles_with_their_id_above_or_below():
    annotations = ImageAnnotations()
    add_boxes(annotations, 5, np.array([7, 9]), np.array([[10.5, 20.0, 30.0, 60.25], [100.0, 50.0, 20.0, 40.0]]), label="gt ",
              label_below=True)
    assert _xy(annotations.points[0]) == [(10.5, 20.0), (40.5, 20.0), (40.5, 80.25), (10.5, 80.25)]
    assert annotations.points[0].type == PointsAnnotation.LINE_LOOP
    assert [text.text for text in annotations.texts] == ["gt 7", "gt 9"]
    assert (annotations.texts[0].position.x, annotations.texts[0].position.y) == (10.5, 96.25)

"""COCO-style keypoint files → our 8 joints, and the PCKh code checked on the PoseTrack sample's head boxes."""

import json

import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.metrics import SkeletonAccumulator
from detta_studio.recording.coco_keypoints import read_keypoint_file
from detta_studio.types import JOINT_NAMES


def test_posetrack_people_get_head_centre_neck_and_mpii_head_size(posetrack_file):
    images = read_keypoint_file(posetrack_file)
    assert len(images) == 3 and all(image.path.is_file() for image in images)
    assert sum(len(image.truth.tracks) for image in images) == 14
    raw = json.loads(posetrack_file.read_text())["annotations"][0]
    first = images[0].truth
    keypoints = np.array(raw["keypoints"], float).reshape(17, 3)
    assert np.allclose(first.skeleton.joints_px[0, 0], (keypoints[1, :2] + keypoints[2, :2]) / 2)  # head_bottom/top
    assert np.allclose(first.skeleton.joints_px[0, 1], (keypoints[5, :2] + keypoints[6, :2]) / 2)  # shoulders
    assert np.allclose(first.skeleton.joints_px[0, 6], keypoints[9, :2])  # left wrist
    x, y, w, h = raw["bbox_head"]
    assert first.head_size_px[0] == pytest.approx(0.6 * np.hypot(w, h))
    assert first.tracks.ids[0] == raw["track_id"]


def test_pckh_on_posetrack_ground_truth_moved_by_known_amounts(posetrack_file):
    """Every labelled joint moved by 0.49 head sizes is correct, by 0.51 head sizes wrong; no prediction is wrong."""
    for factor, expected in ((0.0, 100.0), (0.49, 100.0), (0.51, 0.0)):
        accumulator = SkeletonAccumulator()
        for image in read_keypoint_file(posetrack_file):
            truth = image.truth
            direction = np.array([0.6, 0.8])  # unit length
            moved = truth.skeleton.joints_px + factor * truth.head_size_px[:, None, None] * direction
            accumulator.add(moved, np.ones(moved.shape[:2], bool), truth.skeleton.joints_px, truth.skeleton.visible,
                            truth.head_size_px)
        result = accumulator.result()
        assert all(value == pytest.approx(expected) for value in result["pckh"].values())
        assert result["n"] == sum(int(i.truth.skeleton.visible.sum()) for i in read_keypoint_file(posetrack_file))
    accumulator = SkeletonAccumulator()
    truth = read_keypoint_file(posetrack_file)[0].truth
    half = len(truth.tracks) // 2
    valid = np.zeros(truth.skeleton.visible.shape, bool)
    valid[:half] = True  # the other people have no prediction
    accumulator.add(truth.skeleton.joints_px, valid, truth.skeleton.joints_px, truth.skeleton.visible, truth.head_size_px)
    labelled = truth.skeleton.visible
    assert accumulator.result()["pckh"]["mean"] == pytest.approx(100 * labelled[:half].sum() / labelled.sum())


def _write(path, keypoint_names, keypoints, **extra):
    path.write_text(json.dumps({
        "categories": [{"id": 1, "name": "person", "keypoints": keypoint_names}],
        "images": [{"id": 7, "file_name": "frame.jpg"}],
        "annotations": [{"id": 1, "image_id": 7, "category_id": 1, "bbox": [0, 0, 10, 20], "keypoints": keypoints, **extra}],
    }))


def test_our_named_joints_and_coco_ears(tmp_path):
    ours = tmp_path / "ours.json"
    _write(ours, list(JOINT_NAMES), [v for j in range(8) for v in (j, 10 * j, 2 if j != 3 else 0)], head_size_px=12.5)
    truth = read_keypoint_file(ours)[0].truth
    assert truth.skeleton.joints_px[0, :, 0].tolist()[:3] == [0, 1, 2]
    assert truth.skeleton.visible[0].tolist() == [True, True, True, False, True, True, True, True]
    assert truth.head_size_px[0] == 12.5 and len(truth.tracks) == 1
    coco_names = ["nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
                  "left_elbow", "right_elbow", "left_wrist", "right_wrist"]
    coco = tmp_path / "coco.json"
    points = [[0, 0, 2]] * 3 + [[10, 4, 2], [20, 6, 1]] + [[k, k, 2] for k in range(6)]
    _write(coco, coco_names, [v for p in points for v in p])
    truth = read_keypoint_file(coco)[0].truth
    assert np.allclose(truth.skeleton.joints_px[0, 0], [15, 5]) and truth.skeleton.visible[0, 0]
    assert np.isnan(truth.head_size_px[0])  # no head box: left out of PCKh


def test_bad_keypoint_files_raise_user_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(DettaError, match="not a readable JSON"):
        read_keypoint_file(bad)
    bad.write_text(json.dumps({"images": []}))
    with pytest.raises(DettaError, match="not a COCO keypoint file"):
        read_keypoint_file(bad)
    _write(bad, ["nose", "left_shoulder"], [0, 0, 2, 1, 1, 2])
    with pytest.raises(DettaError, match="lack right_shoulder"):
        read_keypoint_file(bad)

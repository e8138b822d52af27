"""Detectors: HOG on real frames (with ground-plane gating), the depth upper-body detector on ray-cast RGB-D
frames, replay from a recording, and fusion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tests.rgbd_scene import GROUND, INTRINSICS, PERSON_TOP_M, person_box, render

from detta_studio.detect import DETECTORS, DetectionConfig, FusedDetector, HogConfig, make_detector
from detta_studio.detect.replay import ReplayConfig, ReplayDetector
from detta_studio.errors import DettaError
from detta_studio.geometry import iou_matrix, standing_heights_m
from detta_studio.recording import motchallenge
from detta_studio.types import Detections, Frame, GroundPlane, Intrinsics


def tud_frame(folder, index: int) -> Frame:
    bgr = cv2.imread(str(folder / "img1" / f"{index + 1:06d}.jpg"))
    return Frame(index * 40_000_000, index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def test_hog_finds_most_people_on_tud_campus(tud_campus):
    truth = motchallenge.read_ground_truth(tud_campus / "gt" / "gt.txt")
    detector = make_detector("hog")
    found = total = detections = correct = 0
    for index in (0, 20, 40, 60):
        result = detector.detect(tud_frame(tud_campus, index))
        assert result.source == "hog" and ((result.scores >= 0.5) & (result.scores <= 1)).all()
        iou = iou_matrix(truth[index].tracks.boxes, result.boxes)
        found += int((iou.max(axis=1) >= 0.5).sum())
        correct += int((iou.max(axis=0) >= 0.5).sum())
        total, detections = total + len(iou), detections + len(result)
    assert found / total >= 0.5 and correct / detections >= 0.5  # measured here: 14/21 and 14/21


def test_standing_height_of_a_person_box():
    heights = standing_heights_m(np.array([person_box(0.5, 4.0), person_box(-1.0, 7.0)]), INTRINSICS, GROUND)
    np.testing.assert_allclose(heights, PERSON_TOP_M, atol=1e-6)


def test_ground_gating_keeps_only_plausible_heights(tud_campus):
    frame = tud_frame(tud_campus, 0)
    level = Frame(frame.timestamp_ns, 0, frame.rgb, None, Intrinsics(500.0, 500.0, 320.0, 200.0, 640, 480), GroundPlane(1.6, 0.0))
    ungated = make_detector("hog", None, DetectionConfig(hog=HogConfig(ground_gating=False))).detect(level)
    gated = make_detector("hog").detect(level)
    heights = standing_heights_m(gated.boxes, level.intrinsics, level.ground_plane)
    assert len(gated) < len(ungated)
    assert ((heights >= 1.4) & (heights <= 2.1)).all()
    assert (iou_matrix(gated.boxes, ungated.boxes).max(axis=1) > 0.999).all()  # gating only removes boxes


def test_depth_detector_finds_the_visible_people():
    people = [(-0.8, 4.0), (0.6, 3.0), (1.5, 6.5)]  # the third stands behind the second: only its head is seen
    result = make_detector("depth").detect(render(people))
    truth = np.array([person_box(x, y) for x, y in people])
    iou = iou_matrix(truth, result.boxes)
    assert len(result) == 2 and result.source == "depth"
    assert (iou[:2].max(axis=1) >= 0.5).all()
    assert (result.scores >= 0.77).all() and (result.scores <= 1).all()  # agreement >= 0.78 maps to >= 0.77


def test_depth_detector_rejects_a_pillar_and_handles_missing_data():
    from tests import rgbd_scene

    detector = make_detector("depth")
    headless = (rgbd_scene.BODY_TOP_M, rgbd_scene.HEAD_RADIUS_M, rgbd_scene.BODY_RADIUS_M)
    try:  # a post of a person's height, 0.6 m across: no head, no shoulders
        rgbd_scene.BODY_TOP_M, rgbd_scene.HEAD_RADIUS_M, rgbd_scene.BODY_RADIUS_M = 1.72, 1e-4, 0.3
        pillar = render([(0.6, 3.0)])
    finally:
        rgbd_scene.BODY_TOP_M, rgbd_scene.HEAD_RADIUS_M, rgbd_scene.BODY_RADIUS_M = headless
    assert len(detector.detect(pillar)) == 0
    frame = render([(0.6, 3.0)])
    assert len(detector.detect(Frame(0, 0, frame.rgb, None, INTRINSICS, GROUND))) == 0  # no depth: no detections
    assert len(detector.detect(Frame(0, 0, frame.rgb, np.zeros_like(frame.depth), INTRINSICS, GROUND))) == 0
    with pytest.raises(DettaError, match="no ground plane"):
        detector.detect(Frame(0, 7, frame.rgb, frame.depth, INTRINSICS, None))


def test_replay_by_frame_index_and_score_threshold(tmp_path):
    from detta_studio.recording import channels
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.writer import McapWriter

    path = tmp_path / "replay.mcap"
    with McapWriter(path) as writer:
        for index in range(3):
            t = index * 100_000_000
            writer.write_rgb(channels.COLOR, t, np.zeros((8, 8, 3), np.uint8))
            if index != 1:
                stored = Detections([[index, 0, 4, 8], [index, 1, 4, 8]], [0.9, 0.2], "public")
                writer.write_json(channels.PUBLIC_DETECTIONS, t, channels.encode_detections(index, t, stored))
    with Recording(path) as recording:
        detector = make_detector("replay", recording, DetectionConfig(replay=ReplayConfig(min_score=0.5)))
        frames = list(recording.frames())
    results = [detector.detect(frame) for frame in frames]
    assert [len(r) for r in results] == [1, 0, 1]
    assert results[2].boxes[0, 0] == 2 and results[2].source == "replay"


def test_replay_needs_the_channel(tmp_path):
    from detta_studio.recording import channels
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.writer import McapWriter

    path = tmp_path / "plain.mcap"
    with McapWriter(path) as writer:
        writer.write_rgb(channels.COLOR, 0, np.zeros((8, 8, 3), np.uint8))
    with Recording(path) as recording, pytest.raises(DettaError, match="public_detections"):
        make_detector("replay", recording)
    with pytest.raises(DettaError, match="needs a recording"):
        make_detector("replay", None)


def test_fusion_suppresses_overlaps_across_sources():
    first = ReplayDetector({0: Detections([[0, 0, 10, 20], [100, 0, 10, 20]], [0.9, 0.6])})
    second = ReplayDetector({0: Detections([[1, 0, 10, 20], [50, 0, 10, 20]], [0.95, 0.7])})
    fused = FusedDetector({"a": first, "b": second}, nms_iou=0.5).detect(Frame(0, 0, np.zeros((4, 4, 3), np.uint8)))
    assert fused.source == "fused"
    assert fused.scores.tolist() == [0.95, 0.7, 0.6]  # the 0.9 box overlaps the 0.95 one and is dropped
    assert fused.boxes[:, 0].tolist() == [1, 50, 100]


def test_bad_detector_specs():
    for spec, message in (("sift", "unknown detector"), ("", "names no detector"), ("hog,hog", "twice")):
        with pytest.raises(DettaError, match=message):
            make_detector(spec)
    assert set(DETECTORS) == {"hog", "depth", "replay"}

"""Detectors: HOG on real frames (with ground-plane gating), the depth upper-body detector on ray-cast RGB-D
frames, replay from a recording, and fusion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tests.rgbd_scene import GROUND, INTRINSICS, PERSON_TOP_M, person_box, render

from detta_studio.detect import DETECTORS, DetectionConfig, FusedDetector, HogConfig, hog, make_detector
from detta_studio.detect.replay import ReplayConfig, ReplayDetector
from detta_studio.errors import DettaError
from detta_studio.geometry import ground_to_pixels, iou_matrix, pixels_to_ground, standing_heights_m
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
    for config in (HogConfig(), HogConfig(height_tolerance=1.0)):
        gated = make_detector("hog", None, DetectionConfig(hog=config)).detect(level)
        low_m, high_m = hog.gate_heights_m(config)
        heights, unchecked = (standing_heights_m(result.boxes, level.intrinsics, level.ground_plane)
                              for result in (gated, ungated))
        assert ((heights >= low_m) & (heights <= high_m)).all()
        assert not ((unchecked >= low_m) & (unchecked <= high_m)).all()  # the ungated detector keeps what this rejects
        # Gating only removes boxes, though one it removes may have suppressed (NMS) a neighbour that now shows.
        assert (iou_matrix(gated.boxes, ungated.boxes).max(axis=1) > 0.5).all()
    assert hog.gate_heights_m(HogConfig()) == pytest.approx((1.4 / 1.2, 2.1 * 1.2))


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


def _window_box(row: float, scale: float, intrinsics: Intrinsics) -> np.ndarray:
    """The person box of a HOG window at level row ``row`` and ``scale`` (a window is 64 x 128 level px)."""
    _, top, _, height = hog.PERSON_IN_WINDOW
    return np.array([intrinsics.cx, (row + top * 128) * scale, 1.0, height * 128 * scale])


def _stands(box: np.ndarray, intrinsics: Intrinsics, ground: GroundPlane, low_m: float, high_m: float) -> bool:
    """Whether a low_m..high_m person standing at the box's foot point reaches its top edge, by projecting the
    person's foot and head points forward (independent of the analytic inverse the detector uses)."""
    foot = np.array([[box[0] + box[2] / 2, box[1] + box[3]]])
    where = pixels_to_ground(foot, intrinsics, ground)
    if not np.isfinite(where).all():
        return False
    tall, short = (ground_to_pixels(where, intrinsics, ground, h)[0, 1] for h in (high_m, low_m))
    return tall <= box[1] <= short


def test_ground_scan_covers_exactly_the_rows_and_scales_where_a_person_can_stand():
    intrinsics, ground = Intrinsics(500.0, 500.0, 320.0, 200.0, 640, 480), GroundPlane(1.6, 0.05)
    config = HogConfig()
    plan = hog.scan_plan((480, 640), config, intrinsics, ground)
    full = hog.scan_plan((480, 640), config)
    scales = hog.pyramid_scales((480, 640), config.scale_step)
    assert [level.scale for level in full] == scales and len(scales) == 28  # the fallback: every level, every row
    assert all((level.first_row, level.last_row) == (-8, round(480 / level.scale) + 8 - 128 - (round(480 / level.scale) + 16 - 128) % 8)
               for level in full)
    planned = {level.scale: level for level in plan}
    coarse = hog.pyramid_scales((480, 640), config.ground_scale_step)  # every other level of the full scan's
    assert len(coarse) == 14 and np.allclose(coarse, scales[::2])
    assert 0 < len(plan) <= len(coarse)
    for scale in coarse:
        rows = hog.window_rows(round(480 / scale), config.win_stride_px)
        low_m, high_m = 1.4 / config.height_tolerance, 2.1 * config.height_tolerance
        standing = [row for row in rows if _stands(_window_box(row, scale, intrinsics), intrinsics, ground, low_m, high_m)]
        if not standing:
            assert scale not in planned
            continue
        level = planned[scale]
        assert (level.first_row, level.last_row) == (min(standing), max(standing))
    # A band that is wrong by one scale step is caught: the rows of the next level differ.
    assert any(a.first_row != b.first_row or a.last_row != b.last_row for a, b in zip(plan, plan[1:]))


def test_ground_scan_finds_what_the_full_scan_with_gating_finds(tud_campus):
    frame = tud_frame(tud_campus, 0)
    level = Frame(frame.timestamp_ns, 0, frame.rgb, None, Intrinsics(500.0, 500.0, 320.0, 200.0, 640, 480), GroundPlane(1.6, 0.0))
    # At the full scan's pyramid step (every level), the ground scan keeps exactly the full scan's gated boxes.
    ground = make_detector("hog", None, DetectionConfig(hog=HogConfig(ground_scale_step=HogConfig.scale_step)))
    full = make_detector("hog", None, DetectionConfig(hog=HogConfig(ground_scan=False)))
    scanned, reference = ground.detect(level), full.detect(level)
    assert ground.last_plan is not None and full.last_plan is None
    assert len(scanned) == len(reference) > 0
    assert (iou_matrix(scanned.boxes, reference.boxes).max(axis=1) > 0.99).all()
    # Scores agree; windows reaching past the image border see this detector's reflected border, not OpenCV's own.
    assert np.allclose(np.sort(scanned.scores), np.sort(reference.scores), atol=0.01)


def test_default_ground_scan_finds_the_people_the_full_scan_finds_on_pets(pets_recording):
    """The default ground scan (every other level, gate 1.2) against OpenCV's full scan on calibrated real frames:
    at least as many ground-truth people matched (one-to-one, IoU >= 0.5), on fewer levels."""
    from detta_studio.bench.hog import _matches
    from detta_studio.recording.reader import Recording

    with Recording(pets_recording) as recording:
        truth = recording.ground_truth()
        ground = make_detector("hog", recording)
        full = make_detector("hog", None, DetectionConfig(hog=HogConfig(ground_scan=False)))
        found = {"ground": 0, "full": 0}
        for index in sorted(truth)[::120]:
            frame, gt = recording.frame(index), truth[index]
            wanted = gt.tracks.boxes[(gt.visibility >= 0.5) & ~gt.ignore]
            for name, detector in (("ground", ground), ("full", full)):
                found[name] += _matches(wanted, detector.detect(frame).boxes)
            assert 0 < len(ground.last_plan) < len(hog.pyramid_scales((576, 768), HogConfig.scale_step)) / 2
    assert found["ground"] >= found["full"] > 0, found


def test_without_calibration_the_detector_scans_everything(tud_campus):
    frame = tud_frame(tud_campus, 20)
    detector = make_detector("hog")
    result = detector.detect(frame)
    assert detector.last_plan is None  # OpenCV's full multi-scale scan
    reference = make_detector("hog", None, DetectionConfig(hog=HogConfig(ground_scan=False))).detect(frame)
    assert np.array_equal(result.boxes, reference.boxes) and len(result) > 0


def test_pets_calibration_gives_the_ground_plane_of_its_people(pets_recording):
    from detta_studio.recording.reader import Recording

    with Recording(pets_recording) as recording:
        intrinsics, ground = recording.geometry()
        truth = recording.ground_truth()
        detector = make_detector("hog", recording)
        boxes = np.vstack([truth[i].tracks.boxes for i in sorted(truth)[::10]])
        heights = standing_heights_m(boxes, intrinsics, ground)
        assert np.mean((heights >= 1.5) & (heights <= 2.0)) > 0.97  # people of PETS09-S2L1 stand 1.6-2.0 m tall
        result = detector.detect(recording.frame(0))
        assert detector.last_plan is not None and len(detector.last_plan) < len(hog.pyramid_scales((576, 768), 1.05))
        assert ((standing_heights_m(result.boxes, intrinsics, ground) >= 1.4)).all()

"""The ``blazepose`` skeleton module: BlazePose's landmark model on the track crops, batched, converted to ONNX."""

import cv2
import numpy as np
import pytest

from detta_studio.analyze import make_skeleton_module
from detta_studio.analyze.blazepose import refine_from_heatmaps
from detta_studio.errors import DettaError
from detta_studio.recording.motchallenge import read_ground_truth
from detta_studio.types import JOINT_NAMES, Frame, Tracks, TrackState

UPPER = [JOINT_NAMES.index(name) for name in ("head", "neck", "left_shoulder", "right_shoulder")]


def _tracks(boxes):
    n = len(boxes)
    return Tracks(np.arange(n), np.array(boxes, float).reshape(n, 4), np.zeros(n, np.int64),
                  np.full(n, TrackState.CONFIRMED, np.int8))


def _tud_frames(tud_campus, indices):
    truth = read_ground_truth(tud_campus / "gt" / "gt.txt")
    for index in indices:
        image = cv2.imread(str(tud_campus / "img1" / f"{index + 1:06d}.jpg"))[:, :, ::-1].copy()
        yield Frame(0, index, image), _tracks(truth[index].tracks.boxes)


@pytest.fixture(scope="module")
def blazepose():
    return make_skeleton_module("blazepose", {})


def test_heatmap_refinement_moves_confident_landmarks_to_the_weighted_cell_mean():
    heatmaps = np.full((1, 3, 64, 64), -30.0)
    heatmaps[0, 0, 10, 20] = 30.0  # confidence ≈ 1
    heatmaps[0, 0, 10, 21] = 0.0  # confidence 0.5
    heatmaps[0, 1, 40, 40] = -1.0  # confidence 0.27 < 0.5 everywhere: not refined
    landmarks = np.array([[[21.9 / 64, 12.5 / 64], [40.5 / 64, 40.5 / 64], [-0.2, 0.5]]])
    refined = refine_from_heatmaps(landmarks, heatmaps)
    assert refined[0, 0] == pytest.approx([(20 * 1.0 + 21 * 0.5) / 1.5 / 64, 10 / 64], abs=1e-6)
    assert np.array_equal(refined[0, 1:], landmarks[0, 1:])  # unconfident, and outside the heatmap
    far = np.array([[[30.5 / 64, 10.5 / 64], [0, 0], [0, 0]]])  # the peak is 10 cells away: outside the 7x7 kernel
    assert np.array_equal(refine_from_heatmaps(far, heatmaps)[0, 0], far[0, 0])


def test_unknown_backend_and_option_are_refused():
    with pytest.raises(DettaError, match="unknown backend"):
        make_skeleton_module("blazepose", {"backend": "tpu"})
    with pytest.raises(DettaError, match="unknown option"):
        make_skeleton_module("blazepose", {"model_complexity": 2})


def test_a_batch_of_crops_gives_what_each_crop_gives_alone(blazepose, tud_campus):
    frames = list(_tud_frames(tud_campus, [9, 30]))
    crops = np.concatenate([blazepose.crops(frame, tracks).crops for frame, tracks in frames])
    assert len(crops) > blazepose.config.max_batch  # several passes
    one_pass = make_skeleton_module("blazepose", {"max_batch": None})
    singles = [blazepose.predict_crops(crops[k : k + 1]) for k in range(len(crops))]
    for module in (blazepose, one_pass):
        found, landmarks, visibility = module.predict_crops(crops)
        for k, alone in enumerate(singles):
            assert alone[0][0] == found[k]
            assert np.allclose(alone[1][0], landmarks[k], atol=0.05) and np.allclose(alone[2][0], visibility[k], atol=1e-3)


def test_onnx_conversion_computes_what_the_tflite_model_computes(blazepose, tud_campus):
    litert = make_skeleton_module("blazepose", {"backend": "litert"})
    frame, tracks = next(_tud_frames(tud_campus, [30]))
    crops = blazepose.crops(frame, tracks).crops
    onnx_found, onnx_points, onnx_visibility = blazepose.predict_crops(crops)
    lite_found, lite_points, lite_visibility = litert.predict_crops(crops)
    assert np.array_equal(onnx_found, lite_found) and onnx_found.any()
    assert np.abs(onnx_points - lite_points).max() < 0.05  # crop px of 256
    assert np.abs(onnx_visibility - lite_visibility).max() < 1e-3


def test_joints_agree_with_the_mediapipe_path_on_real_crops(blazepose, tud_campus):
    """Same model, same crops; mediapipe's graph adds its own person detector and a rotated region, so joints
    differ somewhat: head, neck and shoulders of most people lie within a tenth of the box height of mediapipe's."""
    mediapipe = make_skeleton_module("mediapipe", {})
    close = compared = 0
    for frame, tracks in _tud_frames(tud_campus, [9, 30, 60]):
        ours, reference = blazepose.analyze(frame, tracks), mediapipe.analyze(frame, tracks)
        assert len(ours) >= len(tracks) // 2
        for k, track_id in enumerate(ours.track_ids):
            if track_id not in reference.track_ids:
                continue
            theirs = reference.joints_px[list(reference.track_ids).index(track_id)]
            height = tracks.boxes[int(track_id), 3]
            compared += 1
            close += bool(np.all(np.linalg.norm(ours.joints_px[k, UPPER] - theirs[UPPER], axis=1) < 0.1 * height))
    assert compared >= 8 and close >= 0.8 * compared


def test_boxes_without_a_crop_are_skipped_with_the_reason(blazepose, tud_campus):
    frame, tracks = next(_tud_frames(tud_campus, [9]))
    boxes = np.vstack([tracks.boxes, [[5000, 0, 50, 100]], [[10, 10, 4, 4]]])
    skeleton = blazepose.analyze(frame, _tracks(boxes))
    assert blazepose.last_skipped[len(boxes) - 2] == "outside the image"
    assert blazepose.last_skipped[len(boxes) - 1].startswith("too small")
    assert len(skeleton) >= 3 and skeleton.joints_px.shape[1:] == (8, 2)
    x, y, w, h = boxes[skeleton.track_ids].T
    neck = skeleton.joints_px[:, JOINT_NAMES.index("neck")]
    assert np.all((neck[:, 0] > x) & (neck[:, 0] < x + w) & (neck[:, 1] > y) & (neck[:, 1] < y + 0.5 * h))
    assert blazepose.cost.last_crops == len(boxes) - 2


def test_a_crop_without_a_pose_is_retried_on_the_region_of_its_landmarks(blazepose, posetrack_file):
    """PoseTrack's seated wheelchair users have squat boxes: the box's square crop is too tight for BlazePose, and
    the second pass on the region from the first pass's landmarks finds them."""
    from detta_studio.evaluate.analysis import _skeleton_frames, _skeleton_rows, _tracks as truth_tracks

    single = make_skeleton_module("blazepose", {"retry_roi": False})
    found = {True: 0, False: 0}
    for frame, truth in _skeleton_frames(posetrack_file, None, False):
        _, ids, boxes = _skeleton_rows(truth)
        tracks = truth_tracks(ids, boxes)
        found[True] += len(blazepose.analyze(frame, tracks))
        found[False] += len(single.analyze(frame, tracks))
        assert blazepose.cost.last_crops == single.cost.last_crops == len(tracks)
    assert found[True] >= found[False] + 3

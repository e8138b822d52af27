"""The ``blazepose`` skeleton module: BlazePose's landmark model on the track crops, converted to ONNX, in float32 on
ONNX Runtime and in bfloat16 on OpenVINO."""

import numpy as np
import pytest

from detta_studio.analyze import make_skeleton_module
from detta_studio.analyze.blazepose import (INPUT_PX, LANDMARKS, TFLITE_OUTPUTS, VALUES_PER_LANDMARK, bundled_model_path,
                                            refine_from_heatmaps)
from detta_studio.analyze.mediapipe_pose import masked_crops
from detta_studio.analyze.openvino_cpu import cpu_has_bf16
from detta_studio.errors import DettaError
from detta_studio.types import JOINT_NAMES
from tests.analyze.people import confirmed_tracks, tud_campus_frame, tud_campus_frames

UPPER = [JOINT_NAMES.index(name) for name in ("head", "neck", "left_shoulder", "right_shoulder")]
needs_bf16 = pytest.mark.skipif(not cpu_has_bf16(), reason="this CPU does not compute bfloat16 natively (no bf16 path)")
PRECISIONS = ["f32", pytest.param("bf16", marks=needs_bf16)]


@pytest.fixture(scope="module")
def blazepose():
    return make_skeleton_module("blazepose", {})


@pytest.fixture(scope="module")
def f32():
    return make_skeleton_module("blazepose", {"precision": "f32"})


def _refine_one_by_one(landmarks_norm, heatmaps):
    """mediapipe's RefineLandmarksFromHeatmap written out landmark by landmark, in float64: the reference."""
    refined = np.array(landmarks_norm, np.float64)
    _, _, height, width = heatmaps.shape
    for k, j in np.ndindex(*landmarks_norm.shape[:2]):
        col, row = int(landmarks_norm[k, j, 0] * width), int(landmarks_norm[k, j, 1] * height)
        if not (0 <= col < width and 0 <= row < height):
            continue
        total = weighted_col = weighted_row = best = 0.0
        for r in range(max(row - 3, 0), min(row + 4, height)):
            for c in range(max(col - 3, 0), min(col + 4, width)):
                confidence = 1 / (1 + np.exp(-np.float64(heatmaps[k, j, r, c])))
                total, weighted_col, weighted_row = total + confidence, weighted_col + confidence * c, weighted_row + confidence * r
                best = max(best, confidence)
        if best >= 0.5 and total > 0:
            refined[k, j] = [weighted_col / total / width, weighted_row / total / height]
    return refined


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


def test_refinement_on_the_model_heatmaps_equals_mediapipe_s_rule_computed_one_by_one(f32, tud_campus):
    """The module reads only the 7 × 7 windows, in float32; the reference reads the cells one by one in float64."""
    frame, tracks = tud_campus_frame(tud_campus, 30)
    crops = f32.crops(frame, tracks).crops[:3]
    landmarks, _, heatmaps = f32._run(crops)
    positions = landmarks.reshape(len(crops), LANDMARKS, VALUES_PER_LANDMARK)[..., :2] / INPUT_PX
    refined = refine_from_heatmaps(positions, heatmaps)
    assert np.abs(refined - positions).max() * INPUT_PX > 0.5  # the refinement moved landmarks
    assert np.abs(refined - _refine_one_by_one(positions, heatmaps)).max() * INPUT_PX < 1e-4


def test_unknown_precision_and_option_are_refused():
    with pytest.raises(DettaError, match="unknown precision"):
        make_skeleton_module("blazepose", {"precision": "int4"})
    with pytest.raises(DettaError, match="unknown option"):
        make_skeleton_module("blazepose", {"model_complexity": 2})


@pytest.mark.parametrize("precision", PRECISIONS)
def test_a_batch_of_crops_gives_exactly_what_each_crop_gives_alone(precision, tud_campus):
    frames = list(tud_campus_frames(tud_campus, [9, 30]))
    singles = make_skeleton_module("blazepose", {"precision": precision, "max_batch": 1})
    crops = np.concatenate([singles.crops(frame, tracks).crops for frame, tracks in frames])
    assert len(crops) > 4  # several passes of 4
    alone = [singles.predict_crops(crops[k : k + 1]) for k in range(len(crops))]
    for max_batch in (4, None):
        batched = make_skeleton_module("blazepose", {"precision": precision, "max_batch": max_batch})
        for together, one_by_one in zip(batched.predict_crops(crops), zip(*alone)):
            assert np.array_equal(together, np.concatenate(one_by_one))


def test_onnx_conversion_computes_what_the_tflite_model_computes(f32, tud_campus):
    """The converted graph in ONNX Runtime (float32) against the unchanged TFLite file in the LiteRT interpreter."""
    from ai_edge_litert.interpreter import Interpreter

    frame, tracks = tud_campus_frame(tud_campus, 30)
    crops = f32.crops(frame, tracks).crops
    interpreter = Interpreter(model_path=str(bundled_model_path()), num_threads=1)
    interpreter.allocate_tensors()
    outputs = {detail["name"]: detail["index"] for detail in interpreter.get_output_details()}
    for crop in crops:
        interpreter.set_tensor(interpreter.get_input_details()[0]["index"], crop[None].astype(np.float32) / 255)
        interpreter.invoke()
        lite = [interpreter.get_tensor(outputs[name]) for name in TFLITE_OUTPUTS]
        ours = f32._run(crop[None])
        assert np.abs(ours[0] - lite[0]).reshape(LANDMARKS, VALUES_PER_LANDMARK)[:, :2].max() < 0.05  # input px of 256
        assert abs(float(ours[1][0, 0]) - float(lite[1][0, 0])) < 1e-3  # pose score
        assert np.abs(ours[2] - lite[2].transpose(0, 3, 1, 2)).max() < 0.05  # heatmap logits, NHWC → NCHW


@needs_bf16
def test_bfloat16_finds_the_same_poses_as_float32_and_moves_landmarks_little(f32, tud_campus):
    bf16 = make_skeleton_module("blazepose", {"precision": "bf16"})
    assert bf16.precision == "bf16" and f32.precision == "f32"
    offsets, same = [], []
    for frame, tracks in tud_campus_frames(tud_campus, range(0, 71, 5)):
        crops = masked_crops(frame, tracks, f32.crops(frame, tracks), f32.config.mask_margin)
        (found_32, points_32, _), (found_16, points_16, _) = f32.predict_crops(crops), bf16.predict_crops(crops)
        same.append(found_32 == found_16)
        both = found_32 & found_16
        offsets.append(np.linalg.norm(points_32[both] - points_16[both], axis=-1)[:, :17].ravel())  # face + arms
    offsets, same = np.concatenate(offsets), np.concatenate(same)
    assert len(same) >= 60 and same.mean() >= 0.9
    assert np.median(offsets) < 2.0 and np.percentile(offsets, 90) < 8.0  # crop px of 256


def test_joints_agree_with_the_mediapipe_path_on_real_crops(blazepose, tud_campus):
    """Same model, same crops; mediapipe's graph adds its own person detector and a rotated region, so joints
    differ somewhat: head, neck and shoulders of most people lie within a tenth of the box height of mediapipe's."""
    mediapipe = make_skeleton_module("mediapipe", {})
    close = compared = 0
    for frame, tracks in tud_campus_frames(tud_campus, [9, 30, 60]):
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
    frame, tracks = tud_campus_frame(tud_campus, 9)
    boxes = np.vstack([tracks.boxes, [[5000, 0, 50, 100]], [[10, 10, 4, 4]]])
    skeleton = blazepose.analyze(frame, confirmed_tracks(boxes))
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

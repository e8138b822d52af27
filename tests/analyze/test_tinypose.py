"""The ``tinypose`` skeleton module: the shipped distilled net, its output contract, batching and its quality on a
synthetic scene of a seed it was not trained on."""

import numpy as np
import pytest

from detta_studio.analyze import make_skeleton_module
from detta_studio.analyze.tinypose import INPUT_PX, SHIPPED_WEIGHTS
from detta_studio.errors import DettaError
from detta_studio.types import JOINT_NAMES
from tests.analyze.people import confirmed_tracks, tud_campus_frame

UNSEEN_SEED = 7  # the shipped weights were trained on synthetic seeds 1-6 (their report lists the files)
# The shipped net scored mean 64.7 % and shoulders 53.8 % PCKh@0.5 on this 3 s scene (2026-12-24); below these, it
# or the crops it is fed have changed for the worse.
MIN_MEAN_PCKH, MIN_SHOULDERS_PCKH, MIN_HEAD_NECK_PCKH = 58.0, 45.0, 90.0


@pytest.fixture(scope="module")
def tinypose():
    return make_skeleton_module("tinypose", {})


def test_the_shipped_model_loads_and_gives_the_contracts_shapes(tinypose, tud_campus):
    assert SHIPPED_WEIGHTS.is_file() and SHIPPED_WEIGHTS.stat().st_size < 4_000_000
    assert all("synthetic-seed0" not in f and "tud" not in f.lower() for f in tinypose.training["config"]["files"])
    frame, tracks = tud_campus_frame(tud_campus, 20)
    crops = tinypose.crops(frame, tracks).crops
    assert crops.shape == (len(tracks), INPUT_PX, INPUT_PX, 3)
    found, joints, confidence = tinypose.predict_crops(crops)
    assert found.shape == (len(tracks),) and found.dtype == bool
    assert joints.shape == (len(tracks), len(JOINT_NAMES), 2) and confidence.shape == (len(tracks), len(JOINT_NAMES))
    assert np.isfinite(joints).all() and ((confidence >= 0) & (confidence <= 1)).all()
    assert ((joints >= 0) & (joints <= INPUT_PX)).all()  # soft-argmax stays on the heatmap
    skeleton = tinypose.analyze(frame, tracks)
    assert set(skeleton.track_ids) | set(tinypose.last_skipped) == set(tracks.ids)
    assert np.array_equal(skeleton.visible, skeleton.confidence >= tinypose.config.min_visibility)


def test_a_batch_of_crops_gives_what_each_crop_gives_alone(tinypose, tud_campus):
    crops = np.concatenate([tinypose.crops(*tud_campus_frame(tud_campus, i)).crops for i in (5, 40)])
    assert len(crops) >= 8
    batched = tinypose.predict_crops(crops)
    in_passes = make_skeleton_module("tinypose", {"max_batch": 3}).predict_crops(crops)
    singles = [tinypose.predict_crops(crops[k : k + 1]) for k in range(len(crops))]
    for result in (batched, in_passes):
        assert np.array_equal(result[0], np.concatenate([s[0] for s in singles]))
        assert np.allclose(result[1], np.concatenate([s[1] for s in singles]), atol=1e-3)
        assert np.allclose(result[2], np.concatenate([s[2] for s in singles]), atol=1e-5)


def test_no_pose_and_unusable_boxes_are_skipped_with_their_reason(tud_campus):
    frame, tracks = tud_campus_frame(tud_campus, 20)
    boxes = np.vstack([tracks.boxes, [[-500, -500, 40, 80]]])
    tracks = confirmed_tracks(boxes)
    strict = make_skeleton_module("tinypose", {"min_presence": 1.01})  # no pose score reaches it
    assert len(strict.analyze(frame, tracks)) == 0
    assert strict.last_skipped[len(boxes) - 1] not in ("", "no pose found in the crop")  # no crop: cut, not scored
    assert all(strict.last_skipped[i] == "no pose found in the crop" for i in range(len(boxes) - 1))
    lenient = make_skeleton_module("tinypose", {"min_presence": 0.0})
    assert list(lenient.analyze(frame, tracks).track_ids) == list(range(len(boxes) - 1))
    with pytest.raises(DettaError, match="unknown option"):
        make_skeleton_module("tinypose", {"backend": "torch"})
    with pytest.raises(DettaError, match="no such weights file"):
        make_skeleton_module("tinypose", {"weights": str(SHIPPED_WEIGHTS.with_name("absent.onnx"))})


@pytest.fixture(scope="module")
def unseen_scene(tmp_path_factory):
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    path = tmp_path_factory.mktemp("tinypose") / f"synthetic-seed{UNSEEN_SEED}.mcap"
    write_synthetic_recording(path, SceneConfig(seed=UNSEEN_SEED, duration_s=3.0, people=5), progress=False)
    return path


def test_quality_on_a_synthetic_scene_it_was_not_trained_on(tinypose, unseen_scene):
    from detta_studio.evaluate.analysis import evaluate_skeleton

    result = evaluate_skeleton(tinypose, unseen_scene, progress=False)
    assert result["people"] >= 50
    assert result["pckh"]["mean"] >= MIN_MEAN_PCKH
    assert result["pckh"]["shoulders"] >= MIN_SHOULDERS_PCKH and result["pckh"]["head_neck"] >= MIN_HEAD_NECK_PCKH

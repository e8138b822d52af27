"""`detta train tinypose`: one tiny epoch end to end (ground-truth targets from a synthetic scene, teacher targets
from PETS09-S2L1 frames), the files it writes, the module loading them, and the evaluation refusing what it
trained on."""

import json

import numpy as np
import pytest

from detta_studio.analyze import make_skeleton_module
from detta_studio.cli import main
from detta_studio.training.tinypose import TinyPoseTrainConfig, load_samples, person_split


@pytest.fixture(scope="module")
def small_scene(tmp_path_factory):
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    path = tmp_path_factory.mktemp("tinypose-train") / "scene.mcap"
    write_synthetic_recording(path, SceneConfig(seed=9, duration_s=0.4, people=3), progress=False)
    return path


@pytest.mark.slow
def test_one_tiny_epoch_writes_a_model_the_module_runs(small_scene, pets_recording, tmp_path, capsys):
    out = tmp_path / "tiny.onnx"
    assert main(["train", "tinypose", "--data", str(small_scene), "--data", str(pets_recording), "--before-frame", "3",
                 "--epochs", "1", "--batch-size", "4", "--val-fraction", "0.2", "--threads", "1",
                 "--label-cache", str(tmp_path / "cache"), "--out", str(out), "--no-progress"]) == 0
    report = json.loads(out.with_suffix(".json").read_text())
    assert [d["recording"] for d in report["data"]] == ["scene.mcap", "pets09-s2l1.mcap"]
    assert all(d["samples"] > 0 for d in report["data"]) and report["epochs_run"] == 1
    assert np.isfinite(report["loss_per_epoch"][0]) and report["split"]["val_samples"] > 0
    assert sorted((tmp_path / "cache").iterdir()) == [tmp_path / "cache" / "pets09-s2l1-before3.npz",
                                                      tmp_path / "cache" / "scene-before3.npz"]
    assert "wrote" in capsys.readouterr().out
    module = make_skeleton_module("tinypose", {"weights": str(out)})
    assert module.training["config"]["files"] == [str(small_scene.resolve()), str(pets_recording.resolve())]
    assert main(["eval", "skeleton", str(small_scene), "--module", "tinypose", "--weights", str(out), "--no-progress"]) == 2


def test_samples_are_only_from_frames_before_the_limit_and_the_split_is_by_person(small_scene, tmp_path):
    samples = load_samples(TinyPoseTrainConfig(recordings=(str(small_scene),), before_frame=4,
                                               label_cache=str(tmp_path)), progress=False)
    assert len(samples) > 0 and samples.frame.max() < 4
    assert samples.crops.shape[1:] == (160, 160, 3)
    assert ((samples.joint_weight == 0) | (samples.joint_weight == 1)).all()  # ground truth: visible or not
    held_out = person_split(samples, 0.4, seed=0)
    assert held_out.any() and not held_out.all()
    assert not set(samples.track_id[held_out]) & set(samples.track_id[~held_out])
    again = load_samples(TinyPoseTrainConfig(recordings=(str(small_scene),), before_frame=4, label_cache=str(tmp_path)),
                         progress=False)  # from the cache
    assert np.array_equal(again.crops, samples.crops) and np.array_equal(again.joints, samples.joints)

"""`detta train head` / `detta eval head` / `detta eval skeleton`: person-disjoint split, reproducibility, never
scoring a person the model trained on, and the JSON keys."""

import json

import pytest
import torch

from detta_studio.analyze.head import BiternionConfig, BiternionHead
from detta_studio.training.head import HeadTrainConfig, split_persons, train_head
from detta_studio.cli import main
from detta_studio.errors import DettaError
from detta_studio.evaluate.analysis import evaluate_head


def test_split_is_person_disjoint_per_recording_and_seeded():
    persons = {"A": [f"A/{i}" for i in range(10)], "B": [f"B/{i}" for i in range(3)], "C": ["C/1"]}
    train, val = split_persons(persons, 0.2, seed=0)
    assert not set(train) & set(val) and set(train) | set(val) == {p for v in persons.values() for p in v}
    assert sum(p.startswith("A/") for p in val) == 2 and sum(p.startswith("B/") for p in val) == 1
    assert "C/1" in train  # a recording with one person cannot give one away
    assert split_persons(persons, 0.2, seed=0) == (train, val) and split_persons(persons, 0.2, seed=1) != (train, val)


def test_training_is_reproducible_and_never_scored_on_its_own_persons(tud_recording, tmp_path):
    config = HeadTrainConfig(recordings=(str(tud_recording),), architecture="gcpr15", epochs=1, batch_size=16, frame_step=1,
                             val_fraction=0.3, threads=1)
    checkpoint, report = train_head(config, progress=False)
    _, again = train_head(config, progress=False)
    assert report["val"]["mae_deg"] == pytest.approx(again["val"]["mae_deg"], abs=1e-4)
    assert report["split"]["val_persons"] and not set(report["split"]["val_persons"]) & set(report["split"]["train_persons"])
    assert report["train"]["n"] + report["val"]["n"] == report["data"][0]["labels"]
    path = tmp_path / "head.pt"
    torch.save(checkpoint, path)
    module = BiternionHead(BiternionConfig(weights=str(path), backend="onnx"))  # float32, as the training's validation
    trained = set(module.training["split"]["train_persons"])
    result = evaluate_head(module, tud_recording, trained, progress=False)
    assert result["persons_excluded_trained_on"] == sorted(trained)
    assert set(result["persons_scored"]) == set(report["split"]["val_persons"])
    assert result["n"] == report["val"]["n"]
    assert result["mae_deg"] == pytest.approx(report["val"]["mae_deg"], abs=1e-3)  # run time crops = training's centre crops
    with pytest.raises(DettaError, match="trained on every labelled person"):
        evaluate_head(module, tud_recording, trained | set(result["persons_scored"]), progress=False)


def test_train_and_eval_commands_write_their_files(tud_recording, tmp_path, capsys):
    weights = tmp_path / "w.pt"
    assert main(["train", "head", "--data", str(tud_recording), "--arch", "gcpr15", "--epochs", "1", "--threads", "1",
                 "--out", str(weights), "--json", str(tmp_path / "train.json"), "--no-progress"]) == 0
    assert weights.is_file() and weights.with_suffix(".onnx").is_file()
    assert {"train", "val", "split", "data"} <= set(json.loads((tmp_path / "train.json").read_text()))
    assert main(["eval", "head", str(tud_recording), "--weights", str(weights), "--backend", "onnx",
                 "--json", str(tmp_path / "eval.json"), "--no-progress"]) == 0
    result = json.loads((tmp_path / "eval.json").read_text())
    assert {"pco", "mae_deg", "n"} <= set(result) and result["n"] > 0
    assert result["module"]["backend"] == "onnx" and result["module"]["trained_on"] == ["TUD-Campus"]
    assert "PCO@45" in capsys.readouterr().out
    # the default backend reads the same .onnx file beside the weights (OpenVINO in bfloat16 where the CPU has it)
    from detta_studio.analyze.openvino_cpu import cpu_has_bf16

    assert main(["eval", "head", str(tud_recording), "--weights", str(weights), "--json", str(tmp_path / "eval2.json"),
                 "--no-progress"]) == 0
    default = json.loads((tmp_path / "eval2.json").read_text())
    assert default["module"]["backend"] == ("openvino" if cpu_has_bf16() else "onnx") and default["n"] == result["n"]
    assert abs(default["pco"] - result["pco"]) <= 100 * 3 / result["n"]  # bfloat16 may move a crop or three across 45°
    assert main(["train", "head", "--data", str(tmp_path / "none.mcap"), "--out", str(weights), "--no-progress"]) == 2


def test_eval_skeleton_on_posetrack_reports_pckh_per_group(posetrack_file, tmp_path):
    out = tmp_path / "skeleton.json"
    assert main(["eval", "skeleton", str(posetrack_file), "--json", str(out), "--no-progress"]) == 0
    result = json.loads(out.read_text())
    assert set(result["pckh"]) == {"head_neck", "shoulders", "elbows", "wrists", "mean"}
    assert result["n"] > 90 and result["offset_px"] > 0 and result["people"] == 14
    assert 20.0 < result["pckh"]["mean"] <= 100.0  # a smoke check of the backend on 3 frames, not a benchmark


def test_eval_skeleton_refuses_the_file_a_model_was_trained_on(posetrack_file, tmp_path):
    weights = tmp_path / "skeleton.pt"
    assert main(["train", "skeleton", "--coco", str(posetrack_file), "--epochs", "1", "--input-px", "64",
                 "--threads", "1", "--out", str(weights), "--no-progress"]) == 0
    assert main(["eval", "skeleton", str(posetrack_file), "--module", "googlenet", "--weights", str(weights),
                 "--no-progress"]) == 2

"""MOT metrics: parity with TrackEval's own MOTChallenge evaluation (1e-6), and the published py-motmetrics
CLEAR counts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detta_studio.evaluate import mot
from detta_studio.recording import motchallenge
from detta_studio.types import GroundTruth, Tracks, TrackState

FIELDS = {"HOTA": ("HOTA", "HOTA"), "DetA": ("HOTA", "DetA"), "AssA": ("HOTA", "AssA"), "LocA": ("HOTA", "LocA"),
          "MOTA": ("CLEAR", "MOTA"), "MOTP": ("CLEAR", "MOTP"), "IDF1": ("Identity", "IDF1"), "IDP": ("Identity", "IDP"),
          "IDR": ("Identity", "IDR"), "FP": ("CLEAR", "CLR_FP"), "FN": ("CLEAR", "CLR_FN"), "IDS": ("CLEAR", "IDSW"),
          "FM": ("CLEAR", "Frag"), "MT": ("CLEAR", "MT"), "PT": ("CLEAR", "PT"), "ML": ("CLEAR", "ML")}
PERCENT = {"HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDF1", "IDP", "IDR"}


def trackeval_scores(tmp_path: Path, sequences: dict[str, tuple[Path, Path, int]]) -> dict:
    """Runs TrackEval's own MotChallenge2DBox evaluator (MOT15 benchmark) on gt and result files."""
    import trackeval

    gt_root, tracker_root = tmp_path / "gt", tmp_path / "trackers" / "ours" / "data"
    tracker_root.mkdir(parents=True)
    for name, (gt_file, result_file, length) in sequences.items():
        (gt_root / name / "gt").mkdir(parents=True)
        (gt_root / name / "gt" / "gt.txt").write_bytes(gt_file.read_bytes())
        (gt_root / name / "seqinfo.ini").write_text(f"[Sequence]\nname={name}\nseqLength={length}\n")
        (tracker_root / f"{name}.txt").write_bytes(result_file.read_bytes())
    config = {"GT_FOLDER": str(gt_root), "TRACKERS_FOLDER": str(tmp_path / "trackers"), "BENCHMARK": "MOT15",
              "SKIP_SPLIT_FOL": True, "SEQ_INFO": {n: s[2] for n, s in sequences.items()}, "TRACKERS_TO_EVAL": ["ours"],
              "PRINT_CONFIG": False}
    evaluator = trackeval.Evaluator({"USE_PARALLEL": False, "PRINT_RESULTS": False, "PRINT_CONFIG": False, "TIME_PROGRESS": False,
                                     "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False, "PLOT_CURVES": False, "DISPLAY_LESS_PROGRESS": True})
    metrics = [trackeval.metrics.HOTA({"PRINT_CONFIG": False}), trackeval.metrics.CLEAR({"PRINT_CONFIG": False}),
               trackeval.metrics.Identity({"PRINT_CONFIG": False})]
    results, _ = evaluator.evaluate([trackeval.datasets.MotChallenge2DBox(config)], metrics)
    return results["MotChallenge2DBox"]["ours"]


def assert_parity(ours: dict, theirs: dict) -> None:
    for field, (metric, key) in FIELDS.items():
        value = np.mean(theirs["pedestrian"][metric][key]) * (100 if field in PERCENT else 1)
        assert abs(ours[field] - value) <= 1e-6, (field, ours[field], value)


def write_random_sequence(path: Path, frames: int, people: int, rng: np.random.Generator, ignore_share: float = 0.0) -> None:
    rows = []
    for person in range(1, people + 1):
        start, stop = sorted(rng.integers(0, frames, 2))
        x, y = rng.uniform(0, 500, 2)
        for frame in range(start, stop + 1):
            x, y = x + rng.normal(0, 4), y + rng.normal(0, 2)
            conf = 0 if rng.random() < ignore_share else 1
            rows.append(f"{frame + 1},{person},{x:.2f},{y:.2f},{rng.uniform(30, 40):.2f},{rng.uniform(80, 100):.2f},{conf},-1,-1,-1")
    path.write_text("\n".join(rows) + "\n")


def test_parity_with_trackeval_on_random_sequences(tmp_path):
    rng = np.random.default_rng(7)
    files = {}
    for k in range(3):
        gt, result = tmp_path / f"gt{k}.txt", tmp_path / f"result{k}.txt"
        write_random_sequence(gt, 60, 8, rng, ignore_share=0.1)
        write_random_sequence(result, 60, 11, rng)
        files[f"SEQ-{k}"] = (gt, result, 60)
    theirs = trackeval_scores(tmp_path / "trackeval", files)
    ours = {name: mot.evaluate_sequence(motchallenge.read_ground_truth(gt), motchallenge.read_tracks(result), length)
            for name, (gt, result, length) in files.items()}
    for name in files:
        assert_parity(ours[name], theirs[name])
    assert_parity(mot.combine(ours), theirs["COMBINED_SEQ"])


def test_parity_with_trackeval_on_real_sequences(shared_data, tmp_path):
    from detta_studio.track import make_tracker

    files = {}
    for name in ("PETS09-S2L1", "KITTI-13"):  # both have ignored (conf 0) ground truth
        sequence = motchallenge.read_sequence(shared_data / "mot15" / name)
        tracker = make_tracker("online")
        tracks = {t: tracker.update(sequence.detections.get(t, _no_detections()), int(t * 1e9 / sequence.info.fps))
                  for t in range(sequence.info.length)}
        result = tmp_path / f"{name}.txt"
        motchallenge.write_tracks(result, tracks)
        files[name] = (shared_data / "mot15" / name / "gt" / "gt.txt", result, sequence.info.length)
    theirs = trackeval_scores(tmp_path / "trackeval", files)
    ours = {name: mot.evaluate_sequence(motchallenge.read_ground_truth(gt), motchallenge.read_tracks(result), length)
            for name, (gt, result, length) in files.items()}
    for name in files:
        assert_parity(ours[name], theirs[name])
    assert_parity(mot.combine(ours), theirs["COMBINED_SEQ"])


def _no_detections():
    from detta_studio.types import Detections

    return Detections.empty()


PUBLISHED = {  # py-motmetrics README (../shared/data/reference/published.md); MOTP there is 1 − IoU
    "TUD-Campus": {"FP": 13, "FN": 150, "IDS": 7, "FM": 7, "MT": 1, "PT": 6, "ML": 1, "GT": 8, "MOTA": 52.6, "IDF1": 55.8, "MOTP": 0.277},
    "TUD-Stadtmitte": {"FP": 45, "FN": 452, "IDS": 7, "FM": 6, "MT": 5, "PT": 4, "ML": 1, "GT": 10, "MOTA": 56.4, "IDF1": 64.5, "MOTP": 0.346},
}


@pytest.mark.parametrize("name", list(PUBLISHED))
def test_clear_counts_match_published_py_motmetrics(shared_data, name):
    folder = shared_data / "reference" / "motmetrics_TUD" / name
    scores = mot.evaluate_sequence(motchallenge.read_ground_truth(folder / "gt.txt"), motchallenge.read_tracks(folder / "test.txt"))
    published = PUBLISHED[name]
    for count in ("FP", "FN", "IDS", "FM", "MT", "PT", "ML", "GT"):
        assert scores[count] == published[count], count
    assert round(scores["MOTA"], 1) == published["MOTA"]
    assert round(scores["IDF1"], 1) == published["IDF1"]
    assert round(1 - scores["MOTP"] / 100, 3) == published["MOTP"]


def test_empty_inputs_and_drop_on_ignored():
    box = np.array([[10.0, 10.0, 20.0, 40.0]])
    ignored = GroundTruth(Tracks([1], box, [0], [TrackState.CONFIRMED]), [1.0], [True])
    on_it = Tracks([5], box, [0], [TrackState.CONFIRMED])
    kept = mot.evaluate_sequence({0: ignored}, {0: on_it})
    dropped = mot.evaluate_sequence({0: ignored}, {0: on_it}, drop_tracks_on_ignored=True)
    assert kept["FP"] == 1 and kept["GT"] == 0  # MOT15: ignored ground truth is removed, the track stays an FP
    assert dropped["FP"] == 0
    nothing = mot.evaluate_sequence({}, {}, num_frames=3)
    assert nothing["FP"] == 0 and nothing["FN"] == 0 and nothing["MOTA"] == 0.0

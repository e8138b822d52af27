"""``detta track``, ``detta eval mot`` and ``detta bench tracking`` end to end, and their one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from detta_studio.cli import main
from detta_studio.recording import motchallenge


@pytest.fixture(scope="module")
def tud_recording(tud_campus, tmp_path_factory):
    from detta_studio.recording.importers import import_motchallenge

    path = tmp_path_factory.mktemp("tud") / "tud.mcap"
    import_motchallenge(tud_campus, path, progress=False)
    return path


def test_track_writes_mot_results_and_a_results_mcap(tud_recording, tmp_path, capsys):
    out, results = tmp_path / "tracks.txt", tmp_path / "results.mcap"
    assert main(["track", str(tud_recording), "--detector", "replay", "--tracker", "online", "--out", str(out),
                 "--results", str(results), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "71 frames" in printed and "MOTA" in printed
    tracks = motchallenge.read_tracks(out)
    assert len(tracks) > 60 and all(len(t) <= 10 for t in tracks.values())
    assert main(["eval", "mot", "--gt", str(results), "--json", str(tmp_path / "scores.json")]) == 0
    scores = json.loads((tmp_path / "scores.json").read_text())
    assert scores["combined"]["MOTA"] > 55 and scores["combined"]["GT"] == 8
    assert main(["eval", "mot", "--gt", str(tmp_path / "missing.mcap")]) == 2


def test_eval_mot_on_the_reference_pair(shared_data, tmp_path, capsys):
    folder = shared_data / "reference" / "motmetrics_TUD" / "TUD-Campus"
    assert main(["eval", "mot", "--gt", str(folder / "gt.txt"), "--tracks", str(folder / "test.txt"), "--json", str(tmp_path / "s.json")]) == 0
    combined = json.loads((tmp_path / "s.json").read_text())["combined"]
    assert (combined["FP"], combined["FN"], combined["IDS"]) == (13, 150, 7)


def test_eval_mot_names_the_malformed_line(shared_data, tmp_path, capsys):
    folder = shared_data / "reference" / "motmetrics_TUD" / "TUD-Campus"
    broken = tmp_path / "broken.txt"
    lines = (folder / "test.txt").read_text().splitlines()
    lines[4] = "5,1,abc,10,20,30,1,-1,-1,-1"
    broken.write_text("\n".join(lines))
    assert main(["eval", "mot", "--gt", str(folder / "gt.txt"), "--tracks", str(broken)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "broken.txt:5" in error


def test_track_with_an_unknown_detector_is_a_user_error(tud_recording, capsys):
    assert main(["track", str(tud_recording), "--detector", "yolo", "--no-progress"]) == 2
    assert "unknown detector" in capsys.readouterr().err


def test_bench_tracking_json_shape(shared_data, tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert main(["bench", "tracking", "--data", str(shared_data / "mot15"), "--seqs", "TUD-Campus,KITTI-17", "--repeats", "1",
                 "--no-progress", "--json", str(path)]) == 0
    result = json.loads(path.read_text())
    names = {"mdl", "online", "trackers.sort", "trackers.bytetrack", "trackers.ocsort", "trackers.botsort"}
    assert set(result["sequences"]) == {"TUD-Campus", "KITTI-17"}
    assert all(set(rows) == names for rows in result["sequences"].values())
    assert set(result["combined"]) == names
    for row in result["combined"].values():
        assert set(row) == {"MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP", "fps"}
        assert 0 < row["MOTP"] <= 100 and row["fps"] > 0 and np.isfinite(row["MOTA"])


def test_bench_tracking_robustness_json_shape_and_remap_invariance(shared_data, tmp_path):
    path = tmp_path / "robustness.json"
    assert main(["bench", "tracking", "--robustness", "--data", str(shared_data / "mot15"), "--seqs", "TUD-Campus,KITTI-17",
                 "--variants", "public,fps/4,score^2,thinned", "--trackers", "online,trackers.sort", "--no-progress",
                 "--json", str(path)]) == 0
    variants = json.loads(path.read_text())["variants"]
    assert list(variants) == ["public", "fps/4", "score^2", "thinned"]
    for block in variants.values():
        assert set(block["sequences"]) == {"TUD-Campus", "KITTI-17"}
        assert set(block["combined"]) == {"online", "trackers.sort"}
        assert all(set(row) == {"MOTA", "IDF1", "HOTA", "IDS", "fps"} for row in block["combined"].values())
    public, squared = variants["public"]["combined"]["online"], variants["score^2"]["combined"]["online"]
    assert all(public[k] == squared[k] for k in ("MOTA", "IDF1", "HOTA", "IDS"))  # ranks, not scores
    assert variants["thinned"]["combined"]["online"]["MOTA"] != public["MOTA"]  # the variant changes the input


def test_bench_tracking_rejects_an_unknown_variant(shared_data, capsys):
    assert main(["bench", "tracking", "--robustness", "--data", str(shared_data / "mot15"), "--variants", "fps/3",
                 "--no-progress"]) == 2
    assert "--variants: unknown fps/3" in capsys.readouterr().err


def test_help_names_every_detector_and_tracker():
    from detta_studio.commands import track
    from detta_studio.detect import DETECTORS
    from detta_studio.track import TRACKERS

    assert set(track.DETECTOR_NAMES) == set(DETECTORS) and set(track.TRACKER_NAMES) == set(TRACKERS)


def test_track_with_an_unknown_tracker_is_a_user_error(tud_recording, capsys):
    assert main(["track", str(tud_recording), "--tracker", "sort", "--no-progress"]) == 2
    assert "unknown tracker" in capsys.readouterr().err


def test_bench_tracking_takes_ground_truth_from_another_tree(shared_data, tmp_path):
    import shutil

    sequence = tmp_path / "data" / "TUD-Campus"
    (sequence / "det").mkdir(parents=True)
    shutil.copy(shared_data / "mot15" / "TUD-Campus" / "seqinfo.ini", sequence)
    shutil.copy(shared_data / "mot15" / "TUD-Campus" / "det" / "det.txt", sequence / "det")
    assert main(["bench", "tracking", "--data", str(tmp_path / "data"), "--trackers", "online", "--repeats", "1", "--no-progress"]) == 2
    path = tmp_path / "bench.json"
    assert main(["bench", "tracking", "--data", str(tmp_path / "data"), "--gt-root", str(shared_data / "mot15"),
                 "--trackers", "online", "--repeats", "1", "--no-progress", "--json", str(path)]) == 0
    assert json.loads(path.read_text())["sequences"]["TUD-Campus"]["online"]["MOTA"] > 55


def test_replayed_detections_with_signed_scores_track_as_the_originals(tud_campus, tud_recording, tmp_path):
    """A det.txt on another score scale (DPM-style signed scores, here (score - 1) · 4 ≤ 0) is replayed whole: the
    tracks are those of the original scores, since the trackers use ranks and the replay detector keeps every row."""
    from detta_studio.recording.importers import import_motchallenge

    sequence = tmp_path / "TUD-Campus-signed"
    (sequence / "det").mkdir(parents=True)
    for name in ("seqinfo.ini", "img1", "gt"):
        (sequence / name).symlink_to(tud_campus / name)
    rows = np.loadtxt(tud_campus / "det" / "det.txt", delimiter=",", ndmin=2)
    rows[:, 6] = (rows[:, 6] - 1.0) * 4.0
    assert (rows[:, 6] <= 0).all()
    np.savetxt(sequence / "det" / "det.txt", rows, delimiter=",", fmt="%.6g")
    signed = tmp_path / "signed.mcap"
    import_motchallenge(sequence, signed, progress=False)
    for recording, out in ((tud_recording, tmp_path / "original.txt"), (signed, tmp_path / "signed.txt")):
        assert main(["track", str(recording), "--detector", "replay", "--out", str(out), "--no-progress"]) == 0
    original, replayed = motchallenge.read_tracks(tmp_path / "original.txt"), motchallenge.read_tracks(tmp_path / "signed.txt")
    assert sorted(original) == sorted(replayed)
    assert all(np.allclose(original[f].boxes, replayed[f].boxes, atol=1e-3) for f in original)


def test_track_chooses_the_detector_from_the_channels_as_run_does(tmp_path, capsys):
    """A recording without public detections (a camera's, a bag's) is tracked with `hog` or `depth`, not refused
    for want of detections to replay."""
    from tests.viz.conftest import write_recording

    for depth, expected in ((False, "hog"), (True, "depth")):
        recording = write_recording(tmp_path / f"depth-{depth}.mcap", frames=4, depth=depth)
        assert main(["track", str(recording), "--out", str(tmp_path / "tracks.txt"), "--no-progress"]) == 0
        assert f"detector: {expected} (" in capsys.readouterr().out

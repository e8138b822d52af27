"""The MOTChallenge importer on the real TUD-Campus sequence, and the CLI around it."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from detta_studio.recording import channels
from detta_studio.recording.importers import import_motchallenge
from detta_studio.recording.motchallenge import read_ground_truth
from detta_studio.recording.reader import Recording


def test_tud_campus_import(tud_campus, tmp_path):
    out = tmp_path / "tud.mcap"
    assert import_motchallenge(tud_campus, out, progress=False) == 71
    recording = Recording(out)
    assert (recording.info.frame_count, recording.info.width, recording.info.height) == (71, 640, 480)
    assert recording.info.fps == 25.0
    truth = recording.ground_truth()
    assert len(truth) == 71
    assert sum(len(t.tracks) for t in truth.values()) == 359
    assert len({int(i) for t in truth.values() for i in t.tracks.ids}) == 8
    detections = recording.detections()
    expected = sum(1 for line in (tud_campus / "det" / "det.txt").read_text().splitlines() if line.strip())
    assert sum(len(d) for d in detections.values()) == expected
    # frame 10 decodes to the same pixels as the JPEG file (copied byte for byte)
    import cv2
    original = cv2.cvtColor(cv2.imread(str(tud_campus / "img1" / "000011.jpg")), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(recording.frame(10).rgb, original)
    # ground truth boxes match gt.txt exactly
    direct = read_ground_truth(tud_campus / "gt" / "gt.txt")
    np.testing.assert_array_equal(truth[10].tracks.boxes, direct[10].tracks.boxes)


def test_cli_import_then_info_json(tud_campus, tmp_path):
    out = tmp_path / "tud.mcap"
    run = subprocess.run([sys.executable, "-m", "detta_studio", "import", str(tud_campus), "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    info = subprocess.run([sys.executable, "-m", "detta_studio", "info", str(out), "--json"], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0
    data = json.loads(info.stdout)  # exactly one JSON object
    assert (data["frames"], data["width"], data["height"]) == (71, 640, 480)
    topics = {c["topic"]: c for c in data["channels"]}
    assert topics[channels.PUBLIC_DETECTIONS]["messages"] == 71
    assert topics[channels.GT_TRACKS]["schema"] == "detta.GroundTruthTracks"


def test_pets_import_from_video(shared_data, pets_video, tmp_path):
    out = tmp_path / "pets.mcap"
    assert import_motchallenge(shared_data / "mot15" / "PETS09-S2L1", out, video=pets_video, progress=False) == 795
    recording = Recording(out)
    assert (recording.info.width, recording.info.height, recording.info.fps) == (768, 576, 7.0)
    assert recording.has_topic(channels.PUBLIC_DETECTIONS) and recording.has_topic(channels.GT_TRACKS)
    truth = recording.ground_truth()
    assert truth[0].tracks.ground_xy is not None  # PETS gt carries ground-plane metres


def test_fewer_frames_than_seqinfo_says_are_refused_and_nothing_is_written(tmp_path):
    """An incomplete img1/ (or the wrong video) would give a recording whose later detections and ground truth are
    silently dropped: refused with one line naming the folder and seqLength."""
    import cv2
    import pytest

    from detta_studio.errors import DettaError

    sequence = tmp_path / "seq"
    (sequence / "img1").mkdir(parents=True)
    (sequence / "det").mkdir()
    for index in range(4):
        cv2.imwrite(str(sequence / "img1" / f"{index + 1:06d}.jpg"), np.full((48, 64, 3), 40 * index, np.uint8))
    (sequence / "det" / "det.txt").write_text("".join(f"{f},-1,5,5,10,20,0.9,-1,-1,-1\n" for f in range(1, 7)))
    (sequence / "seqinfo.ini").write_text("[Sequence]\nname=seq\nimDir=img1\nframeRate=10\nseqLength=6\nimWidth=64\n"
                                          "imHeight=48\nimExt=.jpg\n")
    out = tmp_path / "seq.mcap"
    with pytest.raises(DettaError, match=r"seq: img1/ has 4 frames, seqinfo.ini says seqLength=6"):
        import_motchallenge(sequence, out, progress=False)
    assert not out.exists() and not list(tmp_path.glob("*.tmp-*"))
    (sequence / "seqinfo.ini").write_text((sequence / "seqinfo.ini").read_text().replace("seqLength=6", "seqLength=4"))
    assert import_motchallenge(sequence, out, progress=False) == 4

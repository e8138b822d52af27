"""The shipped skeleton ground truth (detta_studio/evaluate/annotated/): each file loads against the recording it was
made for, its people are the MOTChallenge gt's (same boxes, same track ids) with every joint on its person, it stays
out of the frames the distilled skeleton net may train on, and `detta eval skeleton --annotations` scores a module
on it."""

from __future__ import annotations

import json

import numpy as np

from annotator.formats import read_annotations
from detta_studio.cli import main
from detta_studio.evaluate.analysis import ANNOTATED_DIR
from detta_studio.recording.reader import Recording
from detta_studio.training.tinypose import PETS_BEFORE_FRAME

TUD_FILE = ANNOTATED_DIR / "tud-campus.skeletons.json"
PETS_FILE = ANNOTATED_DIR / "pets09-s2l1.skeletons.json"
PETS_B_FILE = ANNOTATED_DIR / "pets09-s2l1-b.skeletons.json"
PETS_FIRST_FRAME = 599
"""0-based index of PETS09-S2L1's MOTChallenge frame 600: the subset starts there; the frames before 500 are what the
distilled skeleton net may train on."""

BOX_MARGIN = 0.25
"""A joint may lie this fraction of the box width outside its person's gt box: PETS09-S2L1's gt boxes are a few pixels
off the people at times (frame 640, track 3: the person's right shoulder 5 px, 0.18 widths, right of its box)."""


def _check_subset(recording_path, path) -> list:
    """The subset's rows, after checking each against the recording's own gt: same box for the same track id in the
    same frame, head and neck labelled (PCKh needs the head size), every labelled joint on the person's box."""
    with Recording(recording_path) as recording:
        rows = read_annotations(recording, path)
        truth = recording.ground_truth()
    assert rows and all(r.joints is not None and r.source == "manual" for r in rows)
    for row in rows:
        gt = truth[row.frame].tracks
        assert row.track_id in gt.ids.tolist(), (row.frame, row.track_id)
        np.testing.assert_allclose(row.box, gt.boxes[gt.ids.tolist().index(row.track_id)], atol=0.01)
        x, y, w, h = row.box
        assert row.joints[0][2] > 0 and row.joints[1][2] > 0, (row.frame, row.track_id)
        for jx, jy, v in row.joints:
            if v:
                assert x - BOX_MARGIN * w <= jx <= x + (1 + BOX_MARGIN) * w, (row.frame, row.track_id, jx)
                assert y <= jy <= y + 0.65 * h, (row.frame, row.track_id, jy)  # the upper body: top 65 % of the box
        head, neck = row.joints[0], row.joints[1]
        assert head[1] < neck[1], (row.frame, row.track_id)  # upright people: the head above the neck
    return rows


def test_tud_campus_subset_fits_the_gt_boxes(tud_recording):
    rows = _check_subset(tud_recording, TUD_FILE)
    assert len(rows) >= 30 and len({r.frame for r in rows}) >= 10


def test_pets_subset_fits_the_gt_boxes_and_stays_after_frame_600(pets_recording):
    rows = _check_subset(pets_recording, PETS_FILE)
    assert len(rows) >= 8 and min(r.frame for r in rows) >= PETS_FIRST_FRAME


def test_second_pets_subset_fits_the_gt_boxes_stays_out_of_training_frames_and_adds_new_rows(pets_recording):
    rows = _check_subset(pets_recording, PETS_B_FILE)
    assert len(rows) >= 100 and len({r.frame for r in rows}) >= 40
    assert min(r.frame for r in rows) >= PETS_BEFORE_FRAME  # the distilled net trains on frames below this one
    scored = {name: sum(r.joints[i][2] == 2 for r in rows for i in (2 * k, 2 * k + 1))
              for k, name in enumerate(("head/neck", "shoulders", "elbows", "wrists"))}
    assert scored["elbows"] >= 60 and scored["wrists"] >= 60, scored  # what the set was made for
    with Recording(pets_recording) as recording:
        first = {(r.frame, r.track_id) for r in read_annotations(recording, PETS_FILE)}
    assert not first & {(r.frame, r.track_id) for r in rows}  # no person scored twice when both sets are used


def test_eval_skeleton_scores_a_module_on_the_tud_subset(tud_recording, tmp_path):
    out = tmp_path / "tud.json"
    assert main(["eval", "skeleton", str(tud_recording), "--annotations", str(TUD_FILE), "--module", "mediapipe",
                 "--no-progress", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    document = json.loads(TUD_FILE.read_text())
    assert result["people"] == len(document["annotations"])
    assert result["n"] == sum(v == 2 for a in document["annotations"] for _, _, v in a["joints"])
    # MediaPipe finds most of these walkers' upper bodies: a broken crop, joint order or left/right mix-up would not.
    assert result["pckh"]["mean"] > 50.0 and result["skipped"] < result["people"] / 4


def test_eval_skeleton_passes_module_options(tud_recording, tmp_path, capsys):
    out = tmp_path / "f32.json"
    assert main(["eval", "skeleton", str(tud_recording), "--annotations", str(TUD_FILE), "--module", "blazepose",
                 "--skeleton-options", '{"precision": "f32"}', "--no-progress", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["module"] == {"name": "blazepose", "precision": "f32"} and result["pckh"]["mean"] > 50.0
    assert main(["eval", "skeleton", str(tud_recording), "--annotations", str(TUD_FILE),
                 "--skeleton-options", '{"precision": "f16"}', "--no-progress"]) == 2
    assert "unknown precision 'f16'" in capsys.readouterr().err
    assert main(["eval", "skeleton", str(tud_recording), "--skeleton-options", "[1]", "--no-progress"]) == 2
    assert "--skeleton-options: expected a JSON object" in capsys.readouterr().err


def test_annotations_of_another_recording_are_refused(pets_recording, capsys):
    assert main(["eval", "skeleton", str(pets_recording), "--annotations", str(TUD_FILE), "--no-progress"]) == 2
    assert "tud-campus.skeletons.json" in capsys.readouterr().err

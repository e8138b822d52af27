"""Ground truth in and out: every export format reads back to the same rows, the ground-truth channels written by
import-gt read back through Recording.ground_truth(), and the commands do it end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from annotator.formats import EXPORTERS, RecordingFacts, detect_format, export_rows, import_rows, write_ground_truth
from annotator.model import Annotation, ground_truth, head_size_px
from annotator.store import AnnotationStore, RecordingIdentity, default_db_path
from detta_studio.cli import main
from detta_studio.errors import DettaError
from detta_studio.metrics import SkeletonAccumulator
from detta_studio.recording import channels, motchallenge
from detta_studio.recording.reader import Recording
from tests.annotator.recordings import FRAMES, walker_boxes, walker_joints


def sample_rows() -> list[Annotation]:
    """Rows with everything a row can hold: yaw across the whole circle, occluded and unlabelled joints, ignore."""
    rows = []
    for frame in range(0, FRAMES, 3):
        for track, box in zip((1, 2), walker_boxes(frame)):
            joints = None
            if track == 1:
                xy = walker_joints(box)
                codes = [2, 2, 2, 1, 2, 2, 0 if frame % 2 else 2, 2]
                joints = tuple((0.0, 0.0, 0) if c == 0 else (float(x), float(y), c) for (x, y), c in zip(xy, codes))
            yaw = None if track == 2 and frame % 2 else -179.0 + (37.5 * frame) % 359
            rows.append(Annotation(frame, track, tuple(float(v) for v in box), yaw, joints,
                                   ignore=(track == 2 and frame == 0), source="import"))
    return rows


@pytest.fixture(scope="module")
def facts(recording_path) -> RecordingFacts:
    with Recording(recording_path) as recording:
        return RecordingFacts.of(recording)


def _key(row: Annotation) -> tuple:
    return row.frame, row.track_id


@pytest.mark.parametrize("fmt", list(EXPORTERS))
def test_export_then_import_gives_the_same_rows(tmp_path, facts, fmt):
    rows = sample_rows()
    out = tmp_path / f"annotations.{fmt}"
    export_rows(rows, facts, fmt, out)
    assert detect_format(out) == fmt
    back = sorted(import_rows(out, facts), key=_key)
    assert [_key(r) for r in back] == [_key(r) for r in sorted(rows, key=_key)]
    for original, read in zip(sorted(rows, key=_key), back):
        assert read.box == pytest.approx(original.box)
        assert read.ignore == original.ignore
        if fmt == "mot":  # boxes only
            assert read.head_yaw_deg is None and read.joints is None
            continue
        assert (read.head_yaw_deg is None) == (original.head_yaw_deg is None)
        if original.head_yaw_deg is not None:
            assert read.head_yaw_deg == pytest.approx(original.head_yaw_deg)
        assert read.joints == original.joints


def test_mot_export_is_what_motchallenge_reads(tmp_path, facts):
    out = tmp_path / "gt.txt"
    export_rows(sample_rows(), facts, "mot", out)
    truth = motchallenge.read_ground_truth(out)
    assert sorted(truth) == list(range(0, FRAMES, 3))
    np.testing.assert_allclose(truth[3].tracks.boxes, walker_boxes(3))
    assert truth[0].ignore.tolist() == [False, True] and truth[3].ignore.tolist() == [False, False]
    assert truth[3].tracks.ground_xy is None
    assert out.read_text().splitlines()[0] == "1,1,20,60,40,120,1,-1,-1,-1"


def test_coco_export_fields(tmp_path, facts):
    out = tmp_path / "coco.json"
    export_rows(sample_rows(), facts, "coco", out)
    document = json.loads(out.read_text())
    category = document["categories"][0]
    assert category["keypoints"][:2] == ["head", "neck"] and len(category["keypoints"]) == 8
    assert [1, 2] in category["skeleton"]
    assert len(document["images"]) == FRAMES and document["images"][3]["frame_index"] == 3
    first = document["annotations"][0]
    assert first["image_id"] == 1 and first["track_id"] == 1 and len(first["keypoints"]) == 24
    assert [(a["iscrowd"], a["ignore"]) for a in document["annotations"][:2]] == [(0, 0), (1, 1)]
    assert first["keypoints"][11] == 1  # right shoulder occluded
    assert first["head_size_px"] == pytest.approx(head_size_px(sample_rows()[0].joints))
    posetrack = tmp_path / "posetrack.json"
    export_rows(sample_rows(), facts, "posetrack", posetrack)
    document = json.loads(posetrack.read_text())
    assert document["images"][0]["vid_id"] == "walkers" and document["images"][1]["is_labeled"] is False
    x, y, w, h = document["annotations"][0]["bbox_head"]
    assert 0.6 * np.hypot(w, h) == pytest.approx(first["head_size_px"])


def test_import_gt_writes_channels_that_read_back(tmp_path, recording_path):
    rows = sample_rows()
    out = tmp_path / "with-gt.mcap"
    with Recording(recording_path) as recording:
        frames = write_ground_truth(recording, rows, out, {"test": True})
    assert frames == FRAMES
    with Recording(out) as result:
        truth = result.ground_truth()
        assert len(result) == FRAMES and result.has_topic(channels.GT_ANNOTATIONS)
        assert "detta.ground_truth" in result.metadata
    assert sorted(truth) == list(range(FRAMES))
    assert len(truth[1].tracks) == 0  # a frame without rows has nobody in it
    for frame in range(0, FRAMES, 3):
        expected = ground_truth([r for r in rows if r.frame == frame])
        got = truth[frame]
        np.testing.assert_array_equal(got.tracks.ids, expected.tracks.ids)
        np.testing.assert_allclose(got.tracks.boxes, expected.tracks.boxes)
        np.testing.assert_array_equal(got.ignore, expected.ignore)
        np.testing.assert_allclose(got.head.yaw_rad, expected.head.yaw_rad)
        np.testing.assert_array_equal(got.skeleton.visible, expected.skeleton.visible)
        np.testing.assert_allclose(got.skeleton.joints_px, expected.skeleton.joints_px)
        np.testing.assert_allclose(got.head_size_px, expected.head_size_px)
    # The ground truth is usable by the keypoint metrics as it is: a perfect prediction scores 100 %.
    accumulator = SkeletonAccumulator()
    for got in truth.values():
        if got.skeleton is not None:
            s = got.skeleton
            accumulator.add(s.joints_px, np.isfinite(s.joints_px).all(axis=2), s.joints_px, s.visible, got.head_size_px)
    assert accumulator.result()["pckh"]["mean"] == 100.0


def test_commands_export_and_import_gt_round_trip(tmp_path, recording_path):
    with Recording(recording_path) as recording:
        identity = RecordingIdentity.of(recording)
    db = tmp_path / "walkers.sqlite"
    with AnnotationStore(db, identity) as store:
        store.add(sample_rows(), "test", "sample")
    coco = tmp_path / "coco.json"
    assert main(["export", str(recording_path), "--db", str(db), "--format", "coco", "--out", str(coco)]) == 0
    with_gt = tmp_path / "with-gt.mcap"
    assert main(["import-gt", str(recording_path), str(coco), "--out", str(with_gt)]) == 0
    from_db = tmp_path / "from-db.mcap"
    assert main(["import-gt", str(recording_path), str(db), "--out", str(from_db)]) == 0
    with Recording(with_gt) as a, Recording(from_db) as b:
        truth_a, truth_b = a.ground_truth(), b.ground_truth()
    for frame in range(0, FRAMES, 3):
        np.testing.assert_allclose(truth_a[frame].skeleton.joints_px, truth_b[frame].skeleton.joints_px)
        np.testing.assert_allclose(truth_a[frame].head.yaw_rad, truth_b[frame].head.yaw_rad)
    # Into a database: new rows are added, rows already there stay.
    fresh = tmp_path / "fresh.sqlite"
    assert main(["import-gt", str(recording_path), str(coco), "--db", str(fresh)]) == 0
    assert main(["import-gt", str(recording_path), str(coco), "--db", str(fresh)]) == 0
    with AnnotationStore(fresh, identity) as store:
        assert len(store.all()) == len(sample_rows())


def test_coco_export_with_the_frames_beside_it(tmp_path, recording_path):
    with Recording(recording_path) as recording:
        identity = RecordingIdentity.of(recording)
        frames = [recording.encoded_image(m, s, c)[0] for _, s, c, m in recording.raw_images()]
    db = tmp_path / "walkers.sqlite"
    with AnnotationStore(db, identity) as store:
        store.add(sample_rows(), "test", "sample")
    out = tmp_path / "coco" / "annotations.json"
    assert main(["export", str(recording_path), "--db", str(db), "--format", "coco", "--with-images", "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    for image in document["images"]:  # every file_name opens, relative to the file's folder, with the frame's bytes
        assert (out.parent / image["file_name"]).read_bytes() == frames[image["frame_index"]]
    assert main(["export", str(recording_path), "--db", str(db), "--format", "mot", "--with-images", "--out", str(out)]) == 2


def test_bad_files_name_the_field(tmp_path, facts, capsys):
    coco = tmp_path / "bad.json"
    document = json.loads(EXPORTERS["coco"](sample_rows(), facts))
    document["annotations"][2]["keypoints"][4] = 5000.0  # neck far outside the image
    coco.write_text(json.dumps(document))
    with pytest.raises(DettaError, match=r"frame 3, track 1: joints.1: neck at \(52, 5000\) lies outside"):
        import_rows(coco, facts)
    document["annotations"][2]["keypoints"] = [1, 2, 3]
    coco.write_text(json.dumps(document))
    with pytest.raises(DettaError, match=r"annotations\[2\]\.keypoints: expected a list of 24 numbers"):
        import_rows(coco, facts)
    document["categories"][0]["keypoints"] = ["nose"] * 8
    coco.write_text(json.dumps(document))
    with pytest.raises(DettaError, match="categories.keypoints: expected the 8 joints"):
        import_rows(coco, facts)
    mot = tmp_path / "gt.txt"
    mot.write_text(f"{FRAMES + 1},1,10,10,20,20,1,-1,-1,-1\n")
    with pytest.raises(DettaError, match="out of range"):
        import_rows(mot, facts)
    assert main(["import-gt", str(facts.name), str(mot), "--out", str(tmp_path / "x.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_export_needs_the_database_of_that_recording(tmp_path, recording_path, capsys):
    assert main(["export", str(recording_path), "--format", "mot", "--out", str(tmp_path / "gt.txt")]) == 2
    assert "no such annotation database" in capsys.readouterr().err
    other = AnnotationStore(tmp_path / "other.sqlite", RecordingIdentity("other.mcap", 5, 64, 48, 0, 4))
    other.close()
    assert main(["export", str(recording_path), "--db", str(tmp_path / "other.sqlite"), "--format", "mot", "--out", "x"]) == 2
    assert "holds annotations of other.mcap" in capsys.readouterr().err
    assert default_db_path(recording_path).name == "walkers.annotations.sqlite"


def test_motchallenge_ground_truth_starts_an_annotation_database_and_exports_for_eval_mot(tmp_path, tud_campus):
    recording = tmp_path / "tud.mcap"
    assert main(["import", str(tud_campus), "--out", str(recording), "--no-progress"]) == 0
    db = tmp_path / "tud.sqlite"
    assert main(["import-gt", str(recording), str(tud_campus / "gt" / "gt.txt"), "--db", str(db)]) == 0
    with Recording(recording) as opened:
        store = AnnotationStore(db, RecordingIdentity.of(opened))
    rows = store.all()
    store.close()
    expected = motchallenge.read_ground_truth(tud_campus / "gt" / "gt.txt")
    assert len(rows) == sum(len(t.tracks) for t in expected.values()) == 359
    out = tmp_path / "gt.txt"
    assert main(["export", str(recording), "--db", str(db), "--format", "mot", "--out", str(out)]) == 0
    again = motchallenge.read_ground_truth(out)
    assert sorted(again) == sorted(expected)
    for frame in expected:
        np.testing.assert_array_equal(again[frame].tracks.ids, expected[frame].tracks.ids)
        np.testing.assert_allclose(again[frame].tracks.boxes, expected[frame].tracks.boxes)
    # `detta eval mot` takes the export as tracks against the original gt.txt, and the MCAP import-gt writes as gt.
    with_gt = tmp_path / "tud-gt.mcap"
    assert main(["import-gt", str(recording), str(db), "--out", str(with_gt)]) == 0
    for truth in (tud_campus / "gt" / "gt.txt", with_gt):
        scores = tmp_path / "scores.json"
        assert main(["eval", "mot", "--gt", str(truth), "--tracks", str(out), "--json", str(scores)]) == 0
        combined = json.loads(scores.read_text())["combined"]
        assert (combined["MOTA"], combined["HOTA"], combined["IDS"], combined["TP"]) == (100.0, 100.0, 0, 359)


def test_the_synthetic_scenes_ground_truth_survives_prefill_export_and_import_gt(tmp_path):
    from annotator.prefill import ground_truth_rows
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    path = tmp_path / "synthetic.mcap"
    write_synthetic_recording(path, SceneConfig(seed=3, duration_s=1.0, people=4), progress=False)
    with Recording(path) as recording:
        rows = ground_truth_rows(recording)
        facts = RecordingFacts.of(recording)
        original = recording.ground_truth()
        exported = tmp_path / "synthetic.json"
        export_rows(rows, facts, "json", exported)
        out = tmp_path / "again.mcap"
        write_ground_truth(recording, import_rows(exported, facts), out, {"test": True})
    with Recording(out) as again:
        truth = again.ground_truth()
        assert again.depth_topic is not None  # every other channel is copied
    compared = 0
    for frame, expected in original.items():
        got = truth[frame]
        np.testing.assert_array_equal(got.tracks.ids, expected.tracks.ids)
        np.testing.assert_allclose(got.tracks.boxes, expected.tracks.boxes)
        yaw = dict(zip(expected.head.track_ids.tolist(), expected.head.yaw_rad))
        np.testing.assert_allclose(got.head.yaw_rad, [yaw[i] for i in got.head.track_ids.tolist()], atol=1e-9)
        ours = {int(i): k for k, i in enumerate(got.skeleton.track_ids)} if got.skeleton is not None else {}
        for k, track_id in enumerate(expected.skeleton.track_ids.tolist()):
            seen = expected.skeleton.visible[k]
            if not seen.any() and track_id not in ours:
                continue  # every joint outside the image: no skeleton to annotate
            mine = ours[track_id]
            np.testing.assert_array_equal(got.skeleton.visible[mine], seen)
            np.testing.assert_allclose(got.skeleton.joints_px[mine][seen], expected.skeleton.joints_px[k][seen])
            # Our head size (from the head and neck joints) matches the scene's crown-to-neck segment within a few %.
            if np.isfinite(got.head_size_px[mine]):
                assert got.head_size_px[mine] == pytest.approx(expected.head_size_px[k], rel=0.05)
                compared += 1
    assert compared > 20


def test_skeletons_only_export_scores_like_the_recording_with_the_same_ground_truth(tmp_path, recording_path):
    """`detta eval skeleton REC --annotations F` (F from `detta export --skeletons-only`) scores the same people and
    joints as `detta eval skeleton` on the copy of REC that `detta import-gt` writes from the same database."""
    with Recording(recording_path) as recording:
        identity = RecordingIdentity.of(recording)
    db = tmp_path / "walkers.sqlite"
    with AnnotationStore(db, identity) as store:
        store.add(sample_rows(), "test", "sample")
    subset = tmp_path / "walkers.skeletons.json"
    assert main(["export", str(recording_path), "--db", str(db), "--format", "json", "--skeletons-only", "--out", str(subset)]) == 0
    document = json.loads(subset.read_text())
    with_joints = [r for r in sample_rows() if r.joints is not None]
    assert len(document["annotations"]) == len(with_joints) and all(a["joints"] for a in document["annotations"])
    assert document["recording"]["content_id"] == identity.content_id
    with_gt = tmp_path / "with-gt.mcap"
    assert main(["import-gt", str(recording_path), str(db), "--out", str(with_gt)]) == 0
    results = {}
    for name, command in {"annotations": [str(recording_path), "--annotations", str(subset)], "channel": [str(with_gt)]}.items():
        out = tmp_path / f"{name}.json"
        assert main(["eval", "skeleton", *command, "--module", "mediapipe", "--no-progress", "--json", str(out)]) == 0
        results[name] = json.loads(out.read_text())
    scored = [r for r in with_joints if not r.ignore]
    assert results["annotations"]["people"] == results["channel"]["people"] == len(scored)
    assert results["annotations"]["n"] == results["channel"]["n"] == sum(v == 2 for r in scored for _, _, v in r.joints)
    assert results["annotations"]["pckh"] == results["channel"]["pckh"]


def test_a_json_file_of_another_recording_is_refused(tmp_path, facts):
    document = json.loads(EXPORTERS["json"](sample_rows(), facts))
    assert document["recording"]["content_id"] == facts.content_id != ""
    document["recording"]["content_id"] = "0" * 32
    other = tmp_path / "other.json"
    other.write_text(json.dumps(document))
    with pytest.raises(DettaError, match="recording.content_id: 0{32}, but the recording's is .* another recording"):
        import_rows(other, facts)

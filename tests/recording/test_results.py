"""The results sink copies the input's frames and writes result channels and annotations Foxglove/Rerun can draw."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import McapResultsSink
from detta_studio.recording.writer import McapWriter
from detta_studio.types import Detections, FrameResult, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState
from tests.conftest import gradient_image


def _input(path):
    boxes = np.array([[10.0, 5.0, 20.0, 40.0]])
    with McapWriter(path) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"source": "test", "fps": 10})
        for i in range(4):
            t = i * 100_000_000
            writer.write_rgb(channels.COLOR, t, gradient_image(i))
            truth = GroundTruth(Tracks([7], boxes + i, [0], [TrackState.CONFIRMED]), [1.0], [False])
            for topic, message in channels.encode_ground_truth(i, t, truth).items():
                writer.write_json(topic, t, message)


def test_results_mcap_has_frames_results_annotations_and_config(tmp_path):
    source, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    _input(source)
    recording = Recording(source)
    truth = recording.ground_truth()
    with McapResultsSink(out, recording, {"tracker": "online", "stride": 2}) as sink:
        for frame in recording.frames():
            tracks = Tracks([1], [[10.0 + frame.index, 5, 20, 40]], [frame.index], [TrackState.CONFIRMED])
            head = HeadOrientation([1], [0.3], [5.0], [frame.index % 2 == 1])
            skeleton = Skeleton([1], np.full((1, 8, 2), 20.0), np.ones((1, 8)), np.ones((1, 8), bool))
            sink.write(FrameResult(frame, Detections(tracks.boxes, [0.9], "test"), tracks, head_raw=head, head=head,
                                   skeleton=skeleton, ground_truth=truth[frame.index]))
    results = Recording(out)
    assert len(results) == 4
    np.testing.assert_array_equal(results.frame(2).rgb, recording.frame(2).rgb)  # copied byte for byte
    assert "stride" in results.metadata[channels.METADATA_CONFIG]["json"]
    assert results.metadata["detta.results"]["source_recording"] == str(source)
    assert results.metadata[channels.METADATA_RECORDING]["source"] == "test"
    heads = [channels.decode_head(m) for m in results.json_messages(channels.HEAD_FILTERED)]
    assert [bool(h.predicted[0]) for h in heads] == [False, True, False, True]
    assert len(results.ground_truth()) == 4
    schemas = {c.topic: c.schema for c in results.info.channels}
    assert schemas[channels.ANNOTATIONS] == "foxglove.ImageAnnotations"
    first = next(results.raw_messages([channels.ANNOTATIONS]))
    annotations = ImageAnnotations.FromString(first[2].data)
    kinds = sorted(p.type for p in annotations.points)
    assert len(annotations.texts) == 1 and annotations.texts[0].text == "1"
    assert len(kinds) == 5  # box loop, skeleton lines, skeleton points, raw and filtered head arrows
    assert schemas[channels.ANNOTATED_IMAGE] == "foxglove.CompressedImage"
    assert results.image_topic == channels.COLOR  # the drawn copy is not mistaken for the camera
    box = annotations.points[0]
    assert [(p.x, p.y) for p in box.points] == [(10, 5), (30, 5), (30, 45), (10, 45)]


def test_failed_run_leaves_no_results_file(tmp_path):
    source, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    _input(source)
    recording = Recording(source)
    try:
        with McapResultsSink(out, recording, {}) as sink:
            sink.write(FrameResult(recording.frame(0), Detections.empty(), Tracks.empty()))
            raise RuntimeError("stage failed")
    except RuntimeError:
        pass
    assert list(tmp_path.glob("out.mcap*")) == []

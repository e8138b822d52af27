"""A results MCAP opens in Rerun's own MCAP loader with the annotations drawn (the rasterised copy), and the same
foxglove ImageAnnotations drive the drawing for Foxglove and for the images."""

from __future__ import annotations

import subprocess

import numpy as np
import rerun.chunk
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

from detta_studio.recording import channels
from detta_studio.recording.annotations import add_boxes, draw_annotations, ground_truth_annotations, track_color
from detta_studio.recording.reader import Recording
from detta_studio.viz.rerun_viewer import rerun_binary


def test_rerun_mcap_loader_reads_the_results_and_shows_the_drawn_image(viz_results, tmp_path):
    converted = tmp_path / "converted.rrd"
    binary = str(rerun_binary())
    subprocess.run([binary, "mcap", "convert", str(viz_results), "-o", str(converted)], check=True, capture_output=True, timeout=120)
    verify = subprocess.run([binary, "rrd", "verify", str(converted)], capture_output=True, text=True, timeout=60)
    assert verify.returncode == 0, verify.stderr
    components: dict[str, set[str]] = {}
    images = 0
    for chunk in rerun.chunk.McapReader(viz_results).stream():
        batch = chunk.to_record_batch()
        components.setdefault(chunk.entity_path, set()).update(batch.schema.names)
        if chunk.entity_path == channels.ANNOTATED_IMAGE and "EncodedImage:blob" in batch.schema.names:
            images += chunk.num_rows
    assert "EncodedImage:blob" in components[channels.ANNOTATED_IMAGE]  # an image Rerun draws
    assert images == 24
    assert "EncodedImage:blob" in components[channels.COLOR]
    assert channels.ANNOTATIONS in components  # also there for Foxglove (Rerun keeps it as a message)


def test_drawn_image_has_the_track_boxes_where_the_annotations_put_them(viz_results):
    results = Recording(viz_results)
    drawn = Recording(viz_results, image_topic=channels.ANNOTATED_IMAGE).frame(5).rgb.astype(int)
    plain = results.frame(5).rgb.astype(int)
    x, y, w, h = results.ground_truth()[5].tracks.boxes[1]  # track 2's box (the tracks are the ground truth here)
    rows, column = slice(int(y) + 10, int(y + h) - 10), int(round(x))
    color = np.array(track_color(2)) * 255
    drawn_edge = np.median(drawn[rows, column], axis=0)  # along the left edge (JPEG blurs single pixels)
    plain_edge = np.median(plain[rows, column], axis=0)
    assert np.abs(drawn_edge - color).max() < 40  # the track colour, drawn last
    assert np.abs(plain_edge - color).max() > 100  # and not in the camera frame


def test_draw_annotations_rasterises_boxes_and_labels_in_rgb():
    image = np.zeros((60, 80, 3), np.uint8)
    annotations = ImageAnnotations()
    add_boxes(annotations, 0, np.array([3]), np.array([[10.0, 20.0, 30.0, 25.0]]), color=(1.0, 0.0, 0.0), label="id ")
    out = draw_annotations(image, annotations)
    assert image.max() == 0  # the input is left alone
    assert tuple(out[30, 10]) == (255, 0, 0)  # left edge, red in RGB order
    assert tuple(out[30, 25]) == (0, 0, 0)  # inside stays empty
    assert out[5:19, 10:40].max() > 0  # the label above the box


def test_ground_truth_labels_sit_below_the_box(viz_results):
    truth = Recording(viz_results).ground_truth()[0]
    texts = ground_truth_annotations(0, truth).texts
    x, y, w, h = truth.tracks.boxes[0]
    assert texts[0].text == "gt 1" and texts[0].position.y > y + h

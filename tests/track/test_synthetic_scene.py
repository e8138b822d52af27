"""Detection and tracking on the synthetic RGB-D scene (exact ground truth, depth, intrinsics, ground plane)."""

from __future__ import annotations

import numpy as np
import pytest

from detta_studio import synthetic


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("synthetic") / "scene.mcap"
    synthetic.write_synthetic_recording(path, synthetic.SceneConfig(seed=3, duration_s=2.0, people=3), progress=False)
    return path


def test_depth_detector_and_trackers_on_the_synthetic_scene(scene, tmp_path):
    from detta_studio.commands.demo import track_demo
    from detta_studio.detect import make_detector
    from detta_studio.geometry import iou_matrix
    from detta_studio.recording.reader import Recording

    with Recording(scene) as recording:
        truth = recording.ground_truth()
        detector = make_detector("depth")
        found = total = correct = detections = 0
        for frame in recording.frames(0, len(recording), depth=True):
            result = detector.detect(frame)
            boxes = truth[frame.index].tracks.boxes[~truth[frame.index].ignore]
            iou = iou_matrix(boxes, result.boxes)
            if iou.size:
                found += int((iou.max(axis=1) >= 0.5).sum())
                correct += int((iou.max(axis=0) >= 0.5).sum())
            total, detections = total + len(boxes), detections + len(result)
    assert correct / max(detections, 1) >= 0.8 and found / max(total, 1) >= 0.4
    for tracker in ("online", "mdl"):
        scores = track_demo(scene, tmp_path, "depth", tracker, progress=False)
        assert scores["combined"]["MOTA"] > 30, tracker
    assert (tmp_path / "tracking.png").stat().st_size > 10_000
    assert np.isfinite(scores["combined"]["HOTA"])

"""Skeleton modules: mediapipe's BlazePose mapped to our 8 joints, and the GoogLeNet-17 heatmap net."""

import cv2
import numpy as np
import pytest
import torch

from detta_studio.analyze import SKELETON_MODULES, make_skeleton_module
from detta_studio.analyze.googlenet import GoogLeNet17, heatmap_peaks
from detta_studio.analyze.mediapipe_pose import landmarks_to_joints
from detta_studio.training.skeleton import FLIPPED_JOINTS, SkeletonTrainConfig, train_skeleton
from detta_studio.errors import DettaError
from detta_studio.recording.motchallenge import read_ground_truth
from detta_studio.types import JOINT_NAMES, Frame
from tests.analyze.people import confirmed_tracks


def test_blazepose_landmarks_map_to_our_joints():
    landmarks = np.zeros((1, 33, 2))
    visibility = np.full((1, 33), 0.9)
    landmarks[0, 7], landmarks[0, 8] = [10, 20], [30, 24]  # ears
    landmarks[0, 11], landmarks[0, 12] = [0, 50], [40, 54]  # shoulders
    landmarks[0, 16] = [99, 98]  # right wrist
    visibility[0, 12] = 0.2
    visibility[0, [0, 7, 8]] = [0.1, 0.3, 0.6]
    joints, confidence = landmarks_to_joints(landmarks, visibility)
    assert np.allclose(joints[0, 0], [20, 22]) and confidence[0, 0] == pytest.approx(0.6)  # head: ear midpoint
    assert np.allclose(joints[0, 1], [20, 52]) and confidence[0, 1] == pytest.approx(0.2)  # neck: shoulder midpoint
    assert np.allclose(joints[0, JOINT_NAMES.index("right_wrist")], [99, 98])


def test_mediapipe_finds_upper_bodies_of_tud_campus_walkers(tud_campus):
    image = cv2.imread(str(tud_campus / "img1" / "000010.jpg"))[:, :, ::-1].copy()
    truth = read_ground_truth(tud_campus / "gt" / "gt.txt")[9]
    boxes = np.vstack([truth.tracks.boxes, [[5000, 0, 50, 100]]])
    module = make_skeleton_module("mediapipe", {})
    skeleton = module.analyze(Frame(0, 9, image), confirmed_tracks(boxes))
    assert len(skeleton) >= 3
    assert module.last_skipped[len(boxes) - 1] == "outside the image"
    plausible = 0
    for track_id, joints, visible in zip(skeleton.track_ids, skeleton.joints_px, skeleton.visible):
        x, y, w, h = boxes[track_id]
        upper = joints[visible]
        # Visible upper-body joints lie in the top two thirds of the person's own box (margin for arms), head above
        # neck. BlazePose is rough on these profile views: most, not all, skeletons pass.
        plausible += bool(np.all((upper[:, 0] > x - 0.3 * w) & (upper[:, 0] < x + 1.3 * w))
                          and np.all((upper[:, 1] > y - 0.1 * h) & (upper[:, 1] < y + 0.7 * h))
                          and joints[0, 1] < joints[1, 1])
    assert plausible >= 0.7 * len(skeleton)
    assert module.cost.crops == len(boxes) - 1


def test_googlenet_heatmaps_have_stride_4_and_peaks_map_to_crop_pixels():
    net = GoogLeNet17().eval()
    with torch.inference_mode():
        heatmaps = net(torch.rand(2, 3, 128, 128))
    assert heatmaps.shape == (2, 8, 32, 32) and float(heatmaps.min()) >= 0 and float(heatmaps.max()) <= 1
    synthetic = np.zeros((1, 8, 32, 32))
    synthetic[0, 3, 5, 7] = 1.0
    synthetic[0, 3, 5, 8] = 0.4  # right neighbour higher than left: a quarter pixel to the right
    peaks, values = heatmap_peaks(synthetic)
    assert np.allclose(peaks[0, 3], [(7.25 + 0.5) * 4, (5 + 0.5) * 4]) and values[0, 3] == 1.0


def test_googlenet_needs_weights_unless_untrained():
    assert {"mediapipe", "googlenet"} <= set(SKELETON_MODULES)
    with pytest.raises(DettaError, match="needs weights"):
        make_skeleton_module("googlenet", {})
    module = make_skeleton_module("googlenet", {"untrained": True, "input_px": 64})
    frame = Frame(0, 0, np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8))
    skeleton = module.analyze(frame, confirmed_tracks([[20, 10, 40, 100], [150, 100, 5, 5]]))
    assert skeleton.track_ids.tolist() == [0] and skeleton.joints_px.shape == (1, 8, 2)
    assert 1 in module.last_skipped


def test_flipping_swaps_left_and_right():
    assert [JOINT_NAMES[i] for i in FLIPPED_JOINTS] == [
        "head", "neck", "right_shoulder", "left_shoulder", "right_elbow", "left_elbow", "right_wrist", "left_wrist"]


def test_train_skeleton_from_a_posetrack_file_gives_loadable_weights(posetrack_file, tmp_path):
    config = SkeletonTrainConfig(files=(str(posetrack_file),), input_px=64, epochs=2, batch_size=7, threads=1)
    checkpoint, report = train_skeleton(config, progress=False)
    assert report["people"] == 14 and len(report["loss_per_epoch"]) == 2
    assert report["loss_per_epoch"][1] < report["loss_per_epoch"][0]
    assert set(report["train_pckh"]["pckh"]) == {"head_neck", "shoulders", "elbows", "wrists", "mean"}
    path = tmp_path / "skeleton.pt"
    torch.save(checkpoint, path)
    module = make_skeleton_module("googlenet", {"weights": str(path)})
    assert module.input_px == 64 and module.training["people"] == 14

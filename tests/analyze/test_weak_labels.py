"""Walking-direction labels: the yaw convention, the confidence filters, and PETS09-S2L1 through its Tsai
calibration."""

import numpy as np
import pytest

from detta_studio.training.head_data import head_labels
from detta_studio.analyze.weak_labels import WalkingConfig, image_plane_motion, walking_headings, yaw_from_heading
from detta_studio.errors import DettaError
from detta_studio.recording.motchallenge import read_mot_rows
from detta_studio.recording.reader import Recording
from detta_studio.recording.tsai import parse_tsai_calibration, read_tsai_calibration, rotation_matrix


def test_yaw_convention_relative_to_the_line_of_sight():
    sight = np.array([[0.0, 1.0]] * 4)  # person straight ahead of the camera (x right, y forward)
    heading = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    yaw = yaw_from_heading(heading, sight, np.array([1.0, 0.0]))
    assert np.allclose(yaw, [0.0, np.pi / 2, np.pi, -np.pi / 2])
    # Off to the side, "towards the camera" follows the line of sight, not the optical axis.
    side = yaw_from_heading(np.array([[-1.0, -1.0]]), np.array([[3.0, 3.0]]), np.array([1.0, 0.0]))
    assert side == pytest.approx([0.0])
    # A mirrored world (right axis flipped) flips the sign.
    assert yaw_from_heading(heading[1:2], sight[1:2], np.array([-1.0, 0.0])) == pytest.approx([-np.pi / 2])


def test_only_fast_straight_complete_windows_become_labels():
    fps = 10.0
    frames = np.arange(40)
    t = frames / fps
    straight = np.stack([1.2 * t, np.zeros_like(t)], axis=1)
    headings = walking_headings(frames, straight, fps)
    k = int(round(WalkingConfig().half_window_s * fps))
    assert np.isnan(headings[:k]).all() and np.isnan(headings[-k:]).all()  # incomplete windows
    assert np.allclose(headings[k:-k], [1.0, 0.0])
    slow = walking_headings(frames, straight * 0.2, fps)  # 0.24 m/s
    assert np.isnan(slow).all()
    turning = np.stack([np.cos(2.0 * t), np.sin(2.0 * t)], axis=1)  # 2 m/s on a circle, 2 rad/s turn
    assert np.isnan(walking_headings(frames, turning, fps)).all()
    gap = walking_headings(np.delete(frames, 20), np.delete(straight, 20, axis=0), fps)
    assert np.isnan(gap[20 - k : 20 + k - 1]).all()  # windows over the missing frame are incomplete


def test_image_plane_motion_turns_box_growth_into_approach():
    boxes = np.array([[300.0, 100.0, 40.0, 100.0], [300.0, 100.0, 50.0, 125.0]])
    positions, sight = image_plane_motion(boxes, image_width=640)
    assert positions[1, 1] < positions[0, 1]  # taller box = nearer
    assert np.allclose(positions, sight)


def test_tsai_projection_matches_pets_ground_truth(shared_data):
    folder = shared_data / "mot15" / "PETS09-S2L1"
    camera = read_tsai_calibration(folder / "calibration" / "View_001.xml")
    assert np.allclose(camera.rotation @ camera.rotation.T, np.eye(3))
    rows = read_mot_rows(folder / "gt" / "gt.txt")
    world_mm = np.column_stack([rows[:, 7:9] * 1000.0, np.zeros(len(rows))])
    feet = np.column_stack([rows[:, 2] + rows[:, 4] / 2, rows[:, 3] + rows[:, 5]])
    error = np.linalg.norm(camera.world_to_image(world_mm) - feet, axis=1)
    assert np.median(error) < 2.5 and np.percentile(error, 99) < 3.0  # ../shared/data/README.md: 2.1 / 2.7 px
    assert camera.centre_mm[2] > 5000  # the camera looks down from several metres up


def test_bad_calibrations_raise_one_line_errors(tmp_path):
    with pytest.raises(DettaError, match="no <Extrinsic> element"):
        parse_tsai_calibration('<Camera><Geometry width="1" height="1" dpx="1" dy="1"/><Intrinsic focal="1" kappa1="0" cx="0" cy="0" sx="1"/></Camera>', "x.xml")
    with pytest.raises(DettaError, match="not a calibration XML"):
        parse_tsai_calibration("<Camera", "x.xml")
    with pytest.raises(DettaError, match="cannot read"):
        read_tsai_calibration(tmp_path / "missing.xml")
    assert np.allclose(rotation_matrix(0, 0, 0), np.eye(3))


def test_pets_walking_labels_agree_with_image_motion(pets_recording):
    with Recording(pets_recording) as recording:
        labels = head_labels(recording)
        truth = recording.ground_truth()
    assert labels.name == "PETS09-S2L1" and labels.method == "walking, Tsai ground plane"
    assert labels.count > 3000 and len(labels.persons) == 19
    # Where a labelled person moves clearly sideways in the image, sin(yaw) has the sign of that motion.
    agree = total = 0
    for index, frame_labels in labels.by_frame.items():
        later = truth.get(index + 2)
        if later is None:
            continue
        centre_later = {int(i): b[0] + b[2] / 2 for i, b in zip(later.tracks.ids, later.tracks.boxes)}
        for track_id, box, yaw in zip(frame_labels.track_ids, frame_labels.boxes, frame_labels.yaw_rad):
            if int(track_id) in centre_later and abs(np.sin(yaw)) > 0.7:
                dx = centre_later[int(track_id)] - (box[0] + box[2] / 2)
                if abs(dx) > 3:
                    total += 1
                    agree += np.sign(dx) == np.sign(np.sin(yaw))
    assert total > 500 and agree / total > 0.97


def test_recordings_without_geometry_fall_back_to_the_image_plane(tud_recording):
    with Recording(tud_recording) as recording:
        labels = head_labels(recording)
    assert labels.method.startswith("walking, image plane")
    yaw = np.concatenate([f.yaw_rad for f in labels.by_frame.values()])
    assert labels.count > 40 and np.all(np.isfinite(yaw))

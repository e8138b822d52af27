"""The synthetic ground-truth scene: determinism, the written recording, and ground truth that agrees with the pixels."""

import numpy as np
import pytest

from detta_studio.geometry import wrap_angle
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.synthetic import (
    HEAD_PARTS,
    Glance,
    Part,
    SceneConfig,
    SyntheticScene,
    VisitPlan,
    random_appearance,
    render_synthetic_frame,
    write_synthetic_recording,
)

DEFAULT_FRAMES = (0, 37, 74, 111, 148, 185, 222, 259, 296)


@pytest.fixture(scope="module")
def default_scene():
    return SyntheticScene(SceneConfig())


@pytest.fixture(scope="module")
def default_frames(default_scene):
    return [default_scene.render(i) for i in DEFAULT_FRAMES]


def _walker(track_id, waypoints, start_s=0.0, glances=(Glance(0.0, "ahead"),)):
    appearance = random_appearance(np.random.default_rng(100 + track_id))
    return VisitPlan(track_id, appearance, start_s, np.array(waypoints, float), 1.2, (), tuple(glances))


@pytest.fixture(scope="module")
def scripted_scene():
    """Four walkers for the yaw convention (0-2.6 s), then two crossing at different depths (3-6 s)."""
    plans = [
        _walker(1, [(2.0, 8.0), (1.25, 5.0)]),  # towards the camera, along its line of sight
        _walker(2, [(-1.8, 4.5), (1.2, 4.5)]),  # to the image's right, at x = 0 after 1.5 s
        _walker(3, [(-0.6, 1.8), (-1.6, 4.8)]),  # away from the camera, along its line of sight
        _walker(4, [(-1.5, 9.0), (-1.0, 6.0)], glances=[Glance(0.0, "angle", yaw_rad=0.9)]),  # head turned to its left
        _walker(5, [(-1.8, 3.0), (1.8, 3.0)], start_s=3.0),  # near, to the right
        _walker(6, [(1.8, 6.0), (-1.8, 6.0)], start_s=3.0),  # far, to the left: both at x = 0 after 4.5 s
    ]
    return SyntheticScene(SceneConfig(duration_s=6.0), plans)


def _row(truth, track_id):
    (row,) = np.flatnonzero(truth.tracks.ids == track_id)
    return row


# -- determinism --------------------------------------------------------------------------------------------------


def _same(a, b):
    messages = [channels.encode_ground_truth(f.frame.index, f.frame.timestamp_ns, f.ground_truth) for f in (a, b)]
    return a.frame.rgb.tobytes() == b.frame.rgb.tobytes() and a.frame.depth.tobytes() == b.frame.depth.tobytes() and messages[0] == messages[1]


def test_same_seed_renders_identical_frames_and_ground_truth_and_another_seed_differs():
    config = SceneConfig(seed=5, duration_s=1.0)
    first, second = SyntheticScene(config), SyntheticScene(config)
    assert _same(first.render(7), second.render(7))
    assert _same(first.render(3), render_synthetic_frame(config, 3))
    other = SyntheticScene(SceneConfig(seed=6, duration_s=1.0)).render(7)
    assert other.frame.rgb.tobytes() != first.render(7).frame.rgb.tobytes()
    assert not _same(first.render(7), other)


# -- the written recording ----------------------------------------------------------------------------------------


def test_written_recording_reads_back_with_frames_depth_geometry_and_ground_truth(tmp_path):
    config = SceneConfig(seed=2, duration_s=1.0, people=3)
    path = tmp_path / "synthetic.mcap"
    write_synthetic_recording(path, config, progress=False)
    scene = SyntheticScene(config)
    with Recording(path) as recording:
        assert len(recording) == config.frame_count == 15
        assert (recording.info.width, recording.info.height) == (640, 480)
        assert recording.intrinsics == config.intrinsics
        assert recording.ground_plane == config.ground_plane
        meta = recording.metadata[channels.METADATA_RECORDING]
        assert meta["source"] == "synthetic" and int(meta["seed"]) == 2 and int(meta["people"]) == 3
        assert float(meta["fps"]) == 15.0
        expected_times = [round(i * 1e9 / config.fps) for i in range(config.frame_count)]
        assert recording.timestamps_ns.tolist() == expected_times
        frame = recording.frame(4)
        assert frame.rgb.shape == (480, 640, 3) and frame.depth is not None and frame.depth.shape == (480, 640)
        rendered = scene.render(4)
        assert np.abs(frame.rgb.astype(int) - rendered.frame.rgb).mean() < 3  # only JPEG's loss
        assert np.abs(frame.depth - rendered.frame.depth).max() <= 0.0005 + 1e-6  # millimetre rounding
        truth = recording.ground_truth()
    assert sorted(truth) == list(range(config.frame_count))
    assert any(len(t.tracks) for t in truth.values())
    expected = rendered.ground_truth
    got = truth[4]
    assert got.tracks.ids.tolist() == expected.tracks.ids.tolist()
    assert np.allclose(got.tracks.boxes, expected.tracks.boxes)
    assert np.allclose(got.head.yaw_rad, expected.head.yaw_rad)
    assert np.array_equal(got.skeleton.visible, expected.skeleton.visible)
    assert np.allclose(got.head_size_px, expected.head_size_px)


# -- ground truth against the pixels -----------------------------------------------------------------------------


def test_every_person_in_view_has_a_box_holding_all_their_pixels(default_frames):
    for rendered in default_frames:
        truth = rendered.ground_truth
        ids_in_image = set(np.unique(rendered.person_ids)) - {0}
        assert ids_in_image <= set(truth.tracks.ids.tolist())
        for row, track_id in enumerate(truth.tracks.ids):
            rows, cols = np.nonzero(rendered.person_ids == track_id)
            x, y, w, h = truth.tracks.boxes[row]
            assert 0 <= x and 0 <= y and x + w <= 640 and y + h <= 480  # clipped to the image
            if len(rows):
                assert x <= cols.min() and cols.max() < x + w and y <= rows.min() and rows.max() < y + h
            assert 0.0 <= truth.visibility[row] <= 1.0
            assert (truth.visibility[row] > 0) == (len(rows) > 0)
            assert not truth.ignore[row]
    assert sum(len(f.ground_truth.tracks) for f in default_frames) >= 30


def test_visible_joints_lie_on_their_person_at_the_joints_depth(default_frames):
    checked = 0
    for rendered in default_frames:
        truth = rendered.ground_truth
        skeleton = truth.skeleton
        assert skeleton.track_ids.tolist() == truth.tracks.ids.tolist()
        assert np.all(skeleton.confidence == 1.0)
        for row, track_id in enumerate(truth.tracks.ids):
            x, y, w, h = truth.tracks.boxes[row]
            for joint in np.flatnonzero(skeleton.visible[row]):
                px, py = skeleton.joints_px[row, joint]
                col, line = int(px), int(py)
                assert x <= px <= x + w and y <= py <= y + h
                assert rendered.person_ids[line, col] == track_id
                joint_z = rendered.joints_camera[row, joint, 2]
                assert joint_z - 0.35 < rendered.true_depth[line, col] <= joint_z + 1e-3  # within the largest margin
                sensed = rendered.frame.depth[line, col]
                assert sensed == 0 or abs(sensed - rendered.true_depth[line, col]) < 0.01 * joint_z**2 + 0.02
                checked += 1
            outside = (skeleton.joints_px[row, :, 0] < 0) | (skeleton.joints_px[row, :, 0] >= 640)
            outside |= (skeleton.joints_px[row, :, 1] < 0) | (skeleton.joints_px[row, :, 1] >= 480)
            assert not np.any(skeleton.visible[row] & outside)
    assert checked >= 100


def test_head_pixels_surround_the_head_joint(default_frames):
    checked = 0
    for rendered in default_frames:
        truth = rendered.ground_truth
        on_head = np.isin(rendered.parts, [int(p) for p in HEAD_PARTS])
        for row, track_id in enumerate(truth.tracks.ids):
            rows, cols = np.nonzero(on_head & (rendered.person_ids == track_id))
            if not truth.skeleton.visible[row, 0]:
                continue
            head = truth.skeleton.joints_px[row, 0]
            size = truth.head_size_px[row]
            assert 10 < size < 200
            distance = np.hypot(cols + 0.5 - head[0], rows + 0.5 - head[1])
            assert distance.max() < 0.85 * size + 2
            assert cols.min() <= head[0] <= cols.max() + 1 and rows.min() <= head[1] <= rows.max() + 1
            checked += 1
    assert checked >= 20


def test_sensor_depth_follows_the_true_depth_and_is_unknown_beyond_range(default_frames):
    rendered = default_frames[0]
    true, sensed = rendered.true_depth, rendered.frame.depth
    valid = sensed > 0
    assert valid.mean() > 0.5
    assert np.all(np.abs(sensed[valid] - true[valid]) < 0.01 * true[valid] ** 2 + 0.01)  # about 6 sigma of the noise
    assert not np.any(valid & (true > SceneConfig().max_depth_m))
    assert np.any(true > SceneConfig().max_depth_m)  # the back wall is out of range
    assert not np.array_equal(sensed[valid], true[valid])  # and there is noise


def test_tracks_move_smoothly_with_stable_ids_and_consistent_velocity(default_scene):
    dt = 1.0 / default_scene.config.fps
    checked = 0
    for index in (60, 120, 200):
        a, b = default_scene.render(index).ground_truth, default_scene.render(index + 1).ground_truth
        for track_id in sorted(set(a.tracks.ids.tolist()) & set(b.tracks.ids.tolist())):
            ra, rb = _row(a, track_id), _row(b, track_id)
            step = b.tracks.ground_xy[rb] - a.tracks.ground_xy[ra]
            assert np.allclose(step, 0.5 * (a.tracks.ground_velocity[ra] + b.tracks.ground_velocity[rb]) * dt, atol=0.01)
            assert b.tracks.age[rb] == a.tracks.age[ra] + 1
            # The same person, moved a little: the head (which does not swing like the limbs) steps a few pixels.
            head_step = np.linalg.norm(b.skeleton.joints_px[rb, 0] - a.skeleton.joints_px[ra, 0])
            assert head_step < 0.1 * b.tracks.boxes[rb, 3] + 3
            checked += 1
    assert checked >= 6


def test_people_enter_and_leave_beyond_the_view(default_scene):
    checked = 0
    for plan, motion in zip(default_scene.plans, default_scene.motions):
        for index in (motion.first_frame, motion.last_frame):
            if 0 <= index < len(default_scene):
                assert plan.track_id not in default_scene.render(index).ground_truth.tracks.ids
                checked += 1
    assert checked >= 6
    assert len(default_scene.plans) > default_scene.config.people  # people leave and others come


# -- conventions, with scripted walkers ---------------------------------------------------------------------------


def test_head_yaw_follows_the_projects_convention(scripted_scene):
    truth = scripted_scene.render(22).ground_truth  # 1.47 s: walker 2 is straight ahead of the camera
    yaw = {int(i): float(y) for i, y in zip(truth.head.track_ids, truth.head.yaw_rad)}
    assert yaw[1] == pytest.approx(0.0, abs=0.05)  # walking towards the camera, looking ahead
    assert yaw[2] == pytest.approx(np.pi / 2, abs=0.05)  # walking to the image's right
    assert abs(wrap_angle(yaw[3] - np.pi)) < 0.05  # walking away
    assert yaw[4] == pytest.approx(0.9, abs=0.05)  # facing the camera, head turned to the person's left
    assert np.all(truth.head.confidence == 1.0) and not np.any(truth.head.predicted)


def test_the_face_is_drawn_where_the_yaw_says(scripted_scene):
    rendered = scripted_scene.render(22)
    truth = rendered.ground_truth

    def nose_offset(track_id):
        """Mean x offset (px) of the person's visible nose pixels from the head joint, or None if none show."""
        cols = np.nonzero((rendered.parts == Part.NOSE) & (rendered.person_ids == track_id))[1]
        return None if len(cols) == 0 else cols.mean() + 0.5 - truth.skeleton.joints_px[_row(truth, track_id), 0, 0]

    assert abs(nose_offset(1)) < 2  # yaw 0: the nose in the middle of the face
    assert nose_offset(2) > 3 and nose_offset(4) > 2  # yaw > 0: the face turned towards the image's right
    assert nose_offset(3) is None  # yaw pi: facing away


def test_the_far_shoulder_of_a_side_view_is_self_occluded(scripted_scene):
    truth = scripted_scene.render(22).ground_truth
    visible = truth.skeleton.visible[_row(truth, 2)]  # walking to the right: the person's left side faces away
    assert visible[3] and not visible[2]  # right shoulder seen, left shoulder hidden by the chest
    assert visible[0] and visible[1]


def test_occlusion_lowers_only_the_farther_persons_visibility_and_boxes_stay_amodal(scripted_scene):
    apart, crossing = scripted_scene.render(50).ground_truth, scripted_scene.render(67).ground_truth
    near, far = _row(crossing, 5), _row(crossing, 6)
    assert apart.visibility[_row(apart, 5)] == 1.0 and apart.visibility[_row(apart, 6)] == 1.0
    assert crossing.visibility[near] == 1.0
    assert crossing.visibility[far] < 0.7
    assert not crossing.skeleton.visible[far].all()
    height_apart, height_crossing = apart.tracks.boxes[_row(apart, 6), 3], crossing.tracks.boxes[far, 3]
    assert height_crossing == pytest.approx(height_apart, rel=0.08)  # the box covers the hidden parts too


def test_bad_configs_and_plans_name_what_is_wrong():
    with pytest.raises(ValueError, match="SceneConfig.fps"):
        SceneConfig(fps=0)
    with pytest.raises(ValueError, match="SceneConfig.people"):
        SceneConfig(people=-1)
    with pytest.raises(ValueError, match="waypoints"):
        _walker(1, [(0.0, 3.0)])
    with pytest.raises(ValueError, match="glances"):
        _walker(1, [(0.0, 3.0), (1.0, 3.0)], glances=[Glance(0.0, "sideways")])
